"""The graph tools: the live graph as data (`config`), started as processes (`launcher`, `vpr-launch`),
fed from a bag (`player`, `vpr-play`), checked across processes (`smoke`, `vpr-smoke`), and the node
sections of docs/ros-interface.md rendered from the nodes' own tables (`interface_docs`)."""
