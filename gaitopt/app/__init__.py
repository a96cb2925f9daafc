"""The application: files in, result folders out.

Lives here: problem-file parsing into frozen dataclasses (:mod:`.spec`), whole jobs
behind the commands (:mod:`.workflows`), result summaries (:mod:`.results`), figures
(:mod:`.plots`), the only module that writes result files (:mod:`.io`), the report
(:mod:`.report`), ``gaitopt reproduce`` as stages (:mod:`.reproduce`), the benchmark
(:mod:`.bench`) and the thin command line over all of it (:mod:`.cli`).

May import: every other subpackage; nothing imports ``app`` (the top-level ``gaitopt``
names ``load_problem`` from here, on first use).
"""
