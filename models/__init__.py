"""The shipped MJCF models (package data): one folder per robot with ``<robot>.xml``,
``scene.xml``, README, LICENSE and CHANGELOG."""
