from embody.cli import main

raise SystemExit(main())
