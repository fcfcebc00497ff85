"""The station's web dashboard: the blackboard live in a browser (``comets dashboard``, started by ``comets up``)."""
