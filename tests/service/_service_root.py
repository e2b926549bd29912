"""A minimal Debian root booted with systemd as PID 1 (systemd-nspawn), for the service tier.

The root (debootstrap minbase with systemd, dbus, python3-venv, sudo) is built once and kept
in a cache directory keyed by a hash of what it is made of; every session boots a throw-away
overlay on top of it (or a copy when overlayfs is not available), so the cached root stays
pristine. The overlay's writable layer lives in memory (a tmpfs, when one can be mounted):
what a container writes (a venv of ~33,000 files in the fresh-machine tier) is gone with
it in a moment, where deleting it from a disk mounted with online discard (the project's
machines) costs ~3 ms a file, over 100 s per container. pip's download cache is
bind-mounted into the container at /root/.cache/pip (and uv's at /root/.cache/uv in the
fresh-machine tier), so the dependencies come from the network only once per cache.

Commands run inside with nsenter into the container's namespaces: machinectl and machine
registration need systemd as the host's PID 1, which CI machines do not have.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import shutil
import signal
import subprocess
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

SUITE = "bookworm"
MIRROR = "http://deb.debian.org/debian"
PACKAGES = ("systemd", "systemd-sysv", "dbus", "python3", "python3-venv", "sudo", "make")
# bump when the way the root is made changes (the cache key covers the package list too)
RECIPE = 1
CACHE = Path(os.environ.get("VO2RIG_TEST_ROOT_CACHE", "/var/cache/vo2rig-test-root"))
HOST_TOOLS = ("debootstrap", "systemd-nspawn", "nsenter", "mount")


def missing_tools() -> list[str]:
    return [t for t in HOST_TOOLS if shutil.which(t) is None]


def root_key() -> str:
    spec = f"{RECIPE} {SUITE} minbase {','.join(sorted(PACKAGES))}"
    return hashlib.sha256(spec.encode()).hexdigest()[:16]


def ensure_root(log: Path) -> Path:
    """The cached pristine root, built with debootstrap on first use (about 2-4 minutes)."""
    base = CACHE / root_key()
    root, done = base / "root", base / "complete"
    base.mkdir(parents=True, exist_ok=True)
    with open(base / "lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if done.exists() and root.is_dir():
            return root
        tmp = base / f"build-{os.getpid()}"
        shutil.rmtree(tmp, ignore_errors=True)
        with open(log, "ab") as out:
            subprocess.run(["debootstrap", "--variant=minbase",
                            "--include=" + ",".join(PACKAGES), SUITE, str(tmp), MIRROR],
                           stdout=out, stderr=subprocess.STDOUT, check=True, timeout=1200)
        for p in (tmp / "var/cache/apt/archives").glob("*.deb"):
            p.unlink()
        shutil.rmtree(root, ignore_errors=True)
        tmp.rename(root)
        done.write_text(" ".join(PACKAGES) + "\n")
        return root


class Container:
    """One booted container: `run` executes a shell command line inside it."""

    def __init__(self, work: Path, binds: Sequence[tuple[str, str]] = ()) -> None:
        self.work = work
        self.binds = list(binds)
        self.log = work / "nspawn.log"
        self.root = work / "merged"
        self.proc: subprocess.Popen[bytes] | None = None
        self.leader = 0
        self._overlay = False
        self._tmpfs = False

    # -- life cycle --------------------------------------------------------------------------

    def prepare(self, pristine: Path) -> None:
        self.work.mkdir(parents=True, exist_ok=True)
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", "mode=0755", "vo2rig-test",
                            str(self.work)], capture_output=True, text=True)
        self._tmpfs = r.returncode == 0  # else on the disk, as the directory it is in
        for d in ("upper", "wk", "merged"):
            (self.work / d).mkdir(parents=True, exist_ok=True)
        opts = f"lowerdir={pristine},upperdir={self.work / 'upper'},workdir={self.work / 'wk'}"
        r = subprocess.run(["mount", "-t", "overlay", "overlay", "-o", opts, str(self.root)],
                           capture_output=True, text=True)
        if r.returncode == 0:
            self._overlay = True
        else:  # no overlayfs here: a full copy (slower, same result)
            self.root.rmdir()
            subprocess.run(["cp", "-a", str(pristine), str(self.root)], check=True)

    def boot(self, timeout_s: float = 120.0) -> None:
        cmd = ["systemd-nspawn", "-D", str(self.root), "--boot", "--register=no",
               "--keep-unit", "--machine=vo2rig-test", "--console=read-only",
               # the bench PC's cgroup v2, where DevicePolicy/DeviceAllow are BPF programs:
               # the container may load them
               "--system-call-filter=bpf", "--capability=CAP_BPF"]
        cmd += [f"--bind={src}:{dst}" for src, dst in self.binds]
        env = dict(os.environ, SYSTEMD_NSPAWN_UNIFIED_HIERARCHY="1")
        with open(self.log, "wb") as out:
            self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=out, env=env,
                                         stderr=subprocess.STDOUT, start_new_session=True)
        deadline = time.monotonic() + timeout_s
        while not self.leader:
            if self.proc.poll() is not None:
                raise RuntimeError(f"systemd-nspawn exited {self.proc.returncode}: "
                                   + self.log.read_text(errors="replace")[-3000:])
            if time.monotonic() > deadline:
                raise RuntimeError("the container's init did not appear")
            self.leader = _find_init(self.proc.pid)
            time.sleep(0.1)
        # "offline" until the container's systemd listens on its bus
        state = ""
        while state in ("", "offline") and time.monotonic() < deadline:
            r = self.run("systemctl is-system-running --wait", timeout=timeout_s)
            state = r.stdout.strip()
            time.sleep(0.2)
        if state not in ("running", "degraded"):
            raise RuntimeError(f"the container did not boot: {r.stdout}{r.stderr}\n"
                               + self.run("systemctl --failed --no-pager").stdout)

    def shutdown(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.leader, signal.SIGRTMIN + 4)  # systemd: poweroff
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        if self._overlay:
            subprocess.run(["umount", "-l", str(self.root)], check=False)
        if self._tmpfs:
            subprocess.run(["umount", "-l", str(self.work)], check=False)
        shutil.rmtree(self.work, ignore_errors=True)

    # -- commands inside ---------------------------------------------------------------------

    def run(self, command: str, user: str | None = None, timeout: float = 120.0,
            check: bool = False, env: dict[str, str] | None = None,
            ) -> subprocess.CompletedProcess[str]:
        """`command` through bash inside the container, as root or (login shell) as `user`."""
        base = ["nsenter", "-t", str(self.leader), "-m", "-u", "-i", "-n", "-p", "-r", "-w",
                "env", "-i", "PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin",
                "HOME=/root", "LANG=C.UTF-8", "SYSTEMD_PAGER=", "SYSTEMD_COLORS=0"]
        base += [f"{k}={v}" for k, v in (env or {}).items()]
        if user is None:
            argv = base + ["bash", "-c", command]
        else:
            argv = base + ["runuser", "-l", user, "-c", command]
        r = subprocess.run(argv, capture_output=True, text=True, timeout=timeout)
        if check and r.returncode != 0:
            raise AssertionError(f"`{command}` as {user or 'root'} exited {r.returncode}:\n"
                                 f"{r.stdout}\n{r.stderr}")
        return r

    def write(self, path: str, text: str, mode: int = 0o644) -> None:
        target = self.root / path.lstrip("/")
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(text)
        target.chmod(mode)


def _find_init(nspawn_pid: int) -> int:
    """The container's PID 1: a descendant of systemd-nspawn whose innermost PID is 1."""
    children: dict[int, list[int]] = {}
    nspid: dict[int, list[str]] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            status = (d / "status").read_text()
        except OSError:
            continue
        fields = dict(line.split(":\t", 1) for line in status.splitlines() if ":\t" in line)
        children.setdefault(int(fields.get("PPid", "0")), []).append(int(d.name))
        nspid[int(d.name)] = fields.get("NSpid", "").split()
    todo = list(children.get(nspawn_pid, []))
    while todo:
        pid = todo.pop()
        ids = nspid.get(pid, [])
        if len(ids) >= 2 and ids[-1] == "1":
            return pid
        todo += children.get(pid, [])
    return 0


@contextlib.contextmanager
def booted(work: Path, pristine: Path, binds: Sequence[tuple[str, str]] = (),
           ) -> Iterator[Container]:
    c = Container(work, binds)
    try:
        c.prepare(pristine)
        c.boot()
        yield c
    finally:
        c.shutdown()
