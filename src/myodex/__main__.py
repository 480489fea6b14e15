import sys

from myodex.cli import main

sys.exit(main())
