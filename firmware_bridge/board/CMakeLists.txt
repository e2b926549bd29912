# Board build of the vo2rig DAQ firmware for the Raspberry Pi Pico (RP2040).
# Not built on the development machine; see ../README.md "Build and flash".
#
#   export PICO_SDK_PATH=/path/to/pico-sdk        # 2.x
#   cmake -S firmware_bridge/board -B build/pico -DPICO_BOARD=pico
#   cmake --build build/pico -j                   # -> build/pico/vo2rig_bridge.uf2
cmake_minimum_required(VERSION 3.13)

include(${CMAKE_CURRENT_LIST_DIR}/pico_sdk_import.cmake)

project(vo2rig_bridge C CXX ASM)
set(CMAKE_C_STANDARD 11)
pico_sdk_init()

set(CORE_DIR ${CMAKE_CURRENT_LIST_DIR}/../core)
add_executable(vo2rig_bridge
    main.c
    ads1220.c
    ads1115.c
    mcp4725.c
    ${CORE_DIR}/crc16.c
    ${CORE_DIR}/proto.c
    ${CORE_DIR}/scaling.c
    ${CORE_DIR}/core.c
)
target_include_directories(vo2rig_bridge PRIVATE ${CMAKE_CURRENT_LIST_DIR} ${CORE_DIR})
target_compile_options(vo2rig_bridge PRIVATE -Wall)
target_compile_definitions(vo2rig_bridge PRIVATE
    PICO_STDIO_DEFAULT_CRLF=0                 # frames end in a bare '\n'
    PICO_STDIO_USB_STDOUT_TIMEOUT_US=1000     # a host that stops reading never stalls the loop
    PICO_STDIO_USB_CONNECT_WAIT_TIMEOUT_MS=0  # start serving at once after reset
)
target_link_libraries(vo2rig_bridge
    pico_stdlib
    pico_unique_id
    hardware_spi
    hardware_i2c
    hardware_watchdog
)
pico_enable_stdio_usb(vo2rig_bridge 1)
pico_enable_stdio_uart(vo2rig_bridge 0)
pico_add_extra_outputs(vo2rig_bridge)
