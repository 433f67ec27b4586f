"""``python -m reference_gen.library``: compile the built-in references (see :mod:`.catalogue`)."""

from reference_gen.library.catalogue import main

raise SystemExit(main())
