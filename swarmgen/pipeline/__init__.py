"""Jobs that tie subpackages together (render: scene + flight + renderer -> store)."""
