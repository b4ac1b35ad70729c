"""Studies run with this repository's code: the paper's experiment (issue 7), see docs/results.md.

``python -m studies.study all`` regenerates ``results/study/`` and the tables of the page.
"""
