"""Whole pipelines built from the layers below: the demo (collect, train, DAgger, evaluate).

A pipeline only calls the library functions of `collect`, `policy` and `deploy`; none
of them imports from here.
"""
