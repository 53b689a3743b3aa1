"""oacfw's guides (this folder's ``*.md``), installed with the package as ``oacfw.docs``:
``importlib.resources.files("oacfw.docs") / "plugins.md"``; ``oacfw --help`` prints where."""
