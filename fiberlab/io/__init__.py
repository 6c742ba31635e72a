"""Safe readers for user data files: every failure is an :class:`fiberlab.errors.InputError`
naming the file and the problem (images here; force logs and videos in sibling modules).

Force logs: :mod:`fiberlab.io.tables` (one reader for every instrument table, text or Excel
via :mod:`fiberlab.io.excel`, one record or several), :mod:`fiberlab.io.logs` (oscillation
and stretching logs on top of it).  Output folders: :mod:`fiberlab.io.atomic` (fiberlab
replaces only what it wrote, atomically).
"""
