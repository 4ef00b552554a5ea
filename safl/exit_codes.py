"""The exit codes of every safl command (standard library only; any layer may use them)."""

#: success
EXIT_OK = 0
#: a run stopped by a guard (divergence, a safety stop) or a check that failed
EXIT_FAILED = 1
#: bad input: one line naming the field and its valid range, before any work
EXIT_BAD_INPUT = 2
#: Ctrl-C (128 + SIGINT)
EXIT_INTERRUPTED = 130
