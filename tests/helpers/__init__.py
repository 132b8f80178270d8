"""Code that several test files share (importable as ``helpers``: tests/ is on sys.path)."""
