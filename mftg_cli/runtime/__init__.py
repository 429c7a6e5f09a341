"""Running and storing: the results file, atomic outputs, interrupts, the jobs behind the
commands, the validate summary and the numba warm-up. Uses every layer below it; the
numerical layers never import it.
"""
