"""Reading and writing bags, decoding ROS messages, and TUM files."""
