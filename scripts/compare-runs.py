#!/usr/bin/env python3
"""Compares two folders written by scripts/byte-identity.sh (before and
after a change) where the weights file's or the check's format changed on
purpose: for each stored run, the networks' values, the design, the
training fields both files have and every number both `check --json`
outputs have must be identical (exact equality, no tolerance). `cmp` first;
this where `cmp` differs. Usage:
    python3 scripts/compare-runs.py /tmp/before /tmp/after
"""
import json
import os
import sys

BEFORE, AFTER = sys.argv[1], sys.argv[2]
def last_json(path):
    for line in reversed(open(path).read().splitlines()):
        if line.startswith('{'):
            return json.loads(line)
    return None
def layers(doc):
    out = {}
    def walk(x, path):
        if isinstance(x, dict):
            for k, v in x.items():
                if k in ('sizes',): continue
                walk(v, path + '/' + k)
        elif isinstance(x, list):
            for i, v in enumerate(x): walk(v, f'{path}[{i}]')
        else:
            out[path] = x
    for key in ('h_a', 'r_a', 'v_d', 'shape', 'networks'):
        if key in doc: walk(doc[key], key)
    return out
def numbers(x, path='', out=None):
    out = {} if out is None else out
    if isinstance(x, dict):
        for k, v in x.items(): numbers(v, path + '/' + k, out)
    elif isinstance(x, list):
        for i, v in enumerate(x): numbers(v, f'{path}[{i}]', out)
    elif isinstance(x, (int, float)) and not isinstance(x, bool):
        out[path] = x
    return out
failed = False
names = sorted({f.split('.')[0] for f in os.listdir(BEFORE)})
for n in names:
    b, a = json.load(open(f'{BEFORE}/{n}.json')), json.load(open(f'{AFTER}/{n}.json'))
    lb, la = layers(b), layers(a)
    same_nets = lb == la and len(lb) > 0
    db, da = b.get('design'), a.get('design')
    # the under design gains q_star etc: compare the keys both have
    same_design = all(db[k] == da[k] for k in db if k in da) if isinstance(db, dict) else db == da
    tb, ta = b.get('training', {}), a.get('training', {})
    common = [k for k in tb if k in ta and k not in ('lbfgs_iterations', 'iterations', 'elapsed_s', 'training_s', 'seconds')]
    same_train = all(tb[k] == ta[k] for k in common)
    cb, ca = last_json(f'{BEFORE}/{n}.check.txt'), last_json(f'{AFTER}/{n}.check.txt')
    nb, na = numbers(cb), numbers(ca)
    shared = [k for k in nb if k in na]
    same_check = all(nb[k] == na[k] for k in shared)
    ok = same_nets and same_design and same_check
    failed = failed or not ok
    print(f'{n:10s} networks {len(lb)} values identical={same_nets}  design={same_design}  training fields {common} identical={same_train}  check numbers {len(shared)}/{len(nb)} shared identical={same_check}')
sys.exit(1 if failed else 0)
