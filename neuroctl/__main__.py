import sys

from neuroctl.cli import main

sys.exit(main())
