"""Persistence for Pavlov: labelled examples, maps and their migrations.

The caller owns the transaction: repository functions take ``*, session``, add
and flush, and never commit (use :func:`storage.db.transaction`).
"""
