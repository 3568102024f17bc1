"""The paper's thermal-to-depth networks, their training and their ONNX export (``train`` extra).

``config`` (torch-free) holds the configuration dataclasses and reads the TOML file;
``data`` (torch-free) reads converted sequences and cuts them into clips; ``models``,
``losses``, ``trainer`` and ``export`` need torch. Nothing here is imported by the rest
of thermbench: running an exported model is ``thermbench.depth``'s job and needs only
onnxruntime.
"""
