"""Pictures of runs and scenarios: matplotlib figures from saved logs (:mod:`.plots`), the 3-D
Meshcat replay (:mod:`.replay`), block diagrams through Graphviz (:mod:`.diagrams`) and the headless
browser that screenshots a replay (:mod:`.browser`). Reads saved runs and scenarios; runs nothing.
"""
