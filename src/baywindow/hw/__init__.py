"""Hardware adapters: the Hokuyo URG-04LX (SCIP 2.0 over pyserial) and its protocol-level
emulator. Hardware code never imports the maps. ``pip install 'baywindow[hw]'``."""
