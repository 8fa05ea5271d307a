"""Drive it yourself: keyboard and gamepad input as pure functions (``controls``), the road view
(``view``) and the HUD (``hud``) of the window and of every video, the window's loop
(``window``), recordings that replay exactly (``recording``), the ``hmpc play`` / ``hmpc replay``
commands (``commands``) and behaviour cloning from recordings (``bc``). Nothing heavy is
imported here."""
