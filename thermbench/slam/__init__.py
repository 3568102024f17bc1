"""ORB-SLAM3: its settings files and vocabularies, and the backends that run it."""
