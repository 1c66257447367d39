"""`rc-testbed tasks`: list the suite's tasks, tags and Gymnasium ids."""

from __future__ import annotations


def register(subparsers) -> None:
    p = subparsers.add_parser("tasks", help="list the registered tasks (domain/task, tags, Gymnasium id)")
    p.add_argument("--tag", help="only tasks with this tag")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from rc_testbed import suite
    from rc_testbed.suite.gym_adapter import env_id

    if args.tag and args.tag not in suite.TAGS:
        from rc_testbed.errors import ArgumentError

        raise ArgumentError(f"--tag {args.tag!r} is no tag; tags are {list(suite.TAGS)}")
    tasks = suite.tasks_with_tag(args.tag) if args.tag else suite.ALL_TASKS
    for domain, task in tasks:
        entry = suite.SCENARIOS[(domain, task)]
        print(f"{domain}/{task:<26} {env_id(domain, task):<38} [{', '.join(entry.get('tags', []))}]")
        print(f"    {entry['description']}")
    return 0
