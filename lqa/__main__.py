from lqa.cli import main

raise SystemExit(main())
