"""Reading and writing bags, decoding ROS messages, TUM files, and the stages' option
dataclasses (``options``: one source for CLI flags, pipeline tables and checks)."""
