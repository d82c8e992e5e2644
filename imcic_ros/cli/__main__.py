"""`python -m imcic_ros.cli`: the same as `imcic`."""

from __future__ import annotations

from imcic_ros.cli import main

raise SystemExit(main())
