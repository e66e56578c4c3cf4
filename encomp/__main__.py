import sys

from encomp.cli import main

sys.exit(main())
