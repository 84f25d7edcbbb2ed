"""Plotting, apart from the algorithms: functions take ``ax=None``, import
matplotlib inside, return artists, and never call ``plt.show()``."""
