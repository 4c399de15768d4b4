"""Analysis tools on top of the core: paper figures, the reproduction report, workspace maps.

Plotting uses matplotlib's object-oriented API on the Agg canvas (no pyplot state, no display);
matplotlib is imported only when a figure is drawn, so importing this package stays light.
"""
