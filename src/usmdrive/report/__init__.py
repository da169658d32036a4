"""The paper's experiments run on the emulator: figures and a Markdown report.

:mod:`usmdrive.report.published` says which published experiment a sweep repeats,
:mod:`usmdrive.report.figures` draws (matplotlib, Agg), :mod:`usmdrive.report.experiments`
runs every experiment and :mod:`usmdrive.report.page` writes ``report.md``.
"""
