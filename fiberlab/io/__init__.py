"""Safe readers for user data files: every failure is an :class:`fiberlab.errors.InputError`
naming the file and the problem (images here; force logs and videos in sibling modules)."""
