"""``python -m reference_gen.library``: compile the built-in references (see :mod:`.build`)."""

from reference_gen.library.build import main

raise SystemExit(main())
