"""The built-in rig directory: the simulated rig's config and self-sensing model, the
experiments, the designed controllers, the plant families and the campaigns.

Read with `importlib.resources` (`vo2rig.config.lookup`), never by a path into a source tree:
an installed wheel carries these files as package data. A lab's own rig directory (made by
`vo2rig init`) holds copies to edit; its files win over these.
"""
