"""Starting the eBert graph: composed in one process or as separate processes (venv-native launcher)."""
