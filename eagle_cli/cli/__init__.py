"""The Typer commands: each module parses its command's options and calls one library function.

The top layer: may import anything in eagle_cli, eval and data_schemas; nothing imports it.
"""
