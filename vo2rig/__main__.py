from vo2rig.cli.main import main

raise SystemExit(main())
