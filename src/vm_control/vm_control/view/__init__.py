"""What a person looks at: the paper's figures (``plots``, ``plot_marks``; vm-plot) and the 3D scene
of the cell (``scene``, drawn live by vm-viz through ``scene_messages`` and to scene.mcap / scene.png
by ``scene_file``, ``scene_figure``)."""
