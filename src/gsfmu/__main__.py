import sys

from gsfmu.cli.main import main

sys.exit(main())
