"""slungload.report: the paper's tables and figures from Results (never re-simulates them).

- ``paper_values``: every number printed in Section 3.3 and Tables 2-5, as data
- ``runs``: the runs of the reproduction (RunPlan), flying one (fly) and its RunRecord
- ``tables``: Tables 2, 3, 5 with ours beside the paper's, differences, Markdown/CSV
- ``figures``: Figures 4-8 (matplotlib, Agg canvas, no pyplot)
- ``runplots``: the plot set of one run (``slungload plot``): swing, tensions, thrust, attitude, errors, track
- ``animate``: the formation in 3-D (``slungload animate``): MP4/GIF and an offline HTML viewer
- ``html``: the self-contained report.html
- ``reproduce``: ``reproduce(out_dir, ...)`` and the ``slungload reproduce`` command
"""
