import sys

from worminator.cli import main

sys.exit(main())
