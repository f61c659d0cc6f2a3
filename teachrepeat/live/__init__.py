"""What the operator sees while a job runs: snapshots of a pass or a teach, and their views.

``status.py`` holds the snapshots (:class:`~teachrepeat.live.status.PassStatus`,
:class:`~teachrepeat.live.status.TeachStatus`), plain data the loop and the
recorder hand to a ``status_sink``; ``view.py`` draws them: a rich ``Live``
panel when standard output is a terminal, a plain line every few seconds on
stderr otherwise. Nothing here imports the runtime: data flows runtime -> sink.
"""
