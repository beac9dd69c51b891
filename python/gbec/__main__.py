import sys

from gbec.cli import main

sys.exit(main())
