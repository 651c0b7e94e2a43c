"""Faces for people and robots (issue 13): the web page, the voice, streams and ROS bags.

* :mod:`mirrorsim.faces.world` -- what a page shows: a perceived scene, its lexicon, a
  recording of the partner and the observer's repertoire (one immutable :class:`World`).
* :mod:`mirrorsim.faces.server` -- ``mirrorsim serve``: a FastAPI app, one websocket and one
  dialogue state per session.
* :mod:`mirrorsim.faces.stream` -- ``mirrorsim recognize --follow``: frame by frame from stdin.
* :mod:`mirrorsim.faces.rosbag` -- ROS 1 / ROS 2 bags in and MCAP out for ``recognize``.
* :mod:`mirrorsim.faces.speech` -- espeak-ng speaks, PocketSphinx hears.
"""
