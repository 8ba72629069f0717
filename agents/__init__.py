"""agents: controllers for ``Overtake-v0`` behind one interface (see :mod:`agents.base`)."""
