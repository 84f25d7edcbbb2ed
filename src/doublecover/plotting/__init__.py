"""Plotting, apart from the algorithms: functions take ``ax=None``, import
matplotlib inside, return artists, never select a backend (the caller does:
the CLI, a notebook, ``MPLBACKEND``) and never call ``plt.show()``.  One
palette (:func:`~doublecover.plotting.palette.robot_color`) gives each robot
the same colour in every picture."""
