"""Matplotlib figures (Agg; functions draw on a given ``ax`` and never call ``plt.show``)."""
