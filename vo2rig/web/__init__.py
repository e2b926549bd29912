"""`vo2rig web`: a live view of the daemon in the browser, in a process of its own.

The page is served by `app` (Starlette); the daemon is reached by `link` over its control
socket (two connections at most, see `link`); `security` holds the Host, Origin and token
checks. The loop's process never serves HTTP. Needs the `web` extra (starlette, uvicorn).
"""
