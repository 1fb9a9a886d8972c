#!/usr/bin/env python3
"""ctest docs/layer_graph: the layer graph as CMake declares it.

Reads build/layer_graph.tsv (cvbar_write_layer_graph in
scripts/cmake/CvbarHelpers.cmake: one line per cvbar library and program,
its folder and its public and private links) and
- fails when a folder links a folder that links it back (folders are the
  layers, so their graph must have no cycle), naming the cycle and the
  targets that make each edge;
- fails on each forbidden edge below (a library whose transitive links reach
  what its layer must never see), and on each forbidden include (a source
  file of a folder that includes, say, <vulkan/vulkan.h> though its layer
  must never see Vulkan);
- fails when README.md's layer table, between the markers
  '<!-- layer graph begin' and '<!-- layer graph end -->', differs from the
  one rendered here. CVBAR_UPDATE_DOCS=1 rewrites it instead.

Usage: layer_graph_test.py --graph build/layer_graph.tsv --readme README.md
Before the real graph it checks itself on a small graph with a folder cycle
and a forbidden edge, so a checker that finds nothing fails.
"""
import argparse
import os
import sys

# (library, what its transitive links must not reach, why). Names are CMake
# targets; a name ending in '*' matches a prefix.
FORBIDDEN = [
    ('cvbar_brick', 'Vulkan::Vulkan', 'the brick layer never sees Vulkan'),
    ('cvbar_brick', 'cvbar_gpu', 'the brick layer never sees the GPU layer'),
    ('cvbar_brick_store', 'Vulkan::Vulkan', 'the brick store never sees Vulkan'),
    ('cvbar_volume', 'Vulkan::Vulkan', 'volumes never see Vulkan'),
    ('cvbar_view', 'Vulkan::Vulkan', 'view geometry never sees Vulkan'),
    ('cvbar_gpu', 'cvbar_volume', 'the GPU layer knows nothing of volumes'),
    ('cvbar_calib', 'cvbar_trackd', 'calibration never sees the daemon'),
    ('cvbar_calib', 'cvbar_net', 'calibration never sees the pose server'),
    ('cvbar_render', 'cvbar_calib', 'the renderer reads canvas files, not the calibration'),
    ('cvbar_render', 'cvbar_net', 'the renderer is a client of the server, never linked to it'),
    ('cvbar_poseclient', 'cvbar_net', 'a client never links the server'),
    ('cvbar_vision', 'cvbar_sources', 'the pipeline never sees where frames come from'),
    ('cvbar_base', 'cvbar_*', 'the base depends on no other layer'),
]
# Folders whose sources must not include a system header at all: the link
# check above cannot see a header-only use (vulkan.h is in /usr/include).
FORBIDDEN_INCLUDES = [
    ('client/brick', '<vulkan/', 'the brick layer never sees Vulkan'),
    ('client/volume', '<vulkan/', 'volumes never see Vulkan'),
    ('client/view', '<vulkan/', 'view geometry never sees Vulkan'),
    ('calib', '"server/trackd/', 'calibration never sees the daemon'),
]
# Libraries the command lines may live in (each binary's app target).
APP_SUFFIX = '_app'

BEGIN = '<!-- layer graph begin'
END = '<!-- layer graph end -->'


def read_graph(path):
    """{target: (kind, folder, [public], [private])}"""
    graph = {}
    with open(path, encoding='utf-8') as f:
        for n, line in enumerate(f, 1):
            fields = line.rstrip('\n').split('\t')
            if len(fields) != 5:
                sys.exit(f'{path}:{n}: expected 5 tab-separated fields, got {len(fields)}')
            name, kind, folder, public, private = fields
            graph[name] = (kind, folder, [x for x in public.split(',') if x],
                           [x for x in private.split(',') if x])
    if not graph:
        sys.exit(f'{path}: no targets (was it written by cvbar_write_layer_graph?)')
    return graph


def links(graph, name):
    kind, folder, public, private = graph[name]
    return public + private


def closure(graph, name):
    """Every target and third-party library name reachable from name."""
    seen, todo = set(), list(links(graph, name)) if name in graph else []
    while todo:
        x = todo.pop()
        if x in seen:
            continue
        seen.add(x)
        if x in graph:
            todo.extend(links(graph, x))
    return seen


def matches(pattern, name):
    return name.startswith(pattern[:-1]) if pattern.endswith('*') else name == pattern


def folder_edges(graph):
    """{(from folder, to folder): [(from target, to target)]}"""
    edges = {}
    for name, (kind, folder, public, private) in graph.items():
        for dep in public + private:
            if dep in graph and graph[dep][1] != folder:
                edges.setdefault((folder, graph[dep][1]), []).append((name, dep))
    return edges


def folder_cycles(graph):
    """Each cycle of the folder graph once, as a list of folders."""
    edges = folder_edges(graph)
    succ = {}
    for a, b in edges:
        succ.setdefault(a, set()).add(b)
    cycles, state = [], {}

    def visit(node, path):
        state[node] = 'open'
        path.append(node)
        for nxt in sorted(succ.get(node, ())):
            if state.get(nxt) == 'open':
                cycles.append(path[path.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, path)
        path.pop()
        state[node] = 'done'

    for node in sorted(succ):
        if node not in state:
            visit(node, [])
    return cycles, edges


def problems(graph):
    out = []
    cycles, edges = folder_cycles(graph)
    for cycle in cycles:
        via = '; '.join(f'{a} -> {b} ({", ".join(f"{x} links {y}" for x, y in edges[(a, b)])})'
                        for a, b in zip(cycle, cycle[1:]))
        out.append(f'folder cycle {" -> ".join(cycle)}: {via}')
    for lib, pattern, why in FORBIDDEN:
        if lib not in graph:
            out.append(f'forbidden edge {lib} -> {pattern}: no target {lib} in the graph')
            continue
        for x in sorted(closure(graph, lib)):
            if matches(pattern, x):
                out.append(f'forbidden edge {lib} -> {x}: {why}')
    for name, (kind, folder, public, private) in graph.items():
        if kind == 'library' and not name.endswith(APP_SUFFIX):
            for x in sorted(closure(graph, name)):
                if x.endswith(APP_SUFFIX) and x in graph:
                    out.append(f'forbidden edge {name} -> {x}: a library never links a command line')
    return out


def include_problems(root):
    out = []
    for folder, needle, why in FORBIDDEN_INCLUDES:
        top = os.path.join(root, folder)
        if not os.path.isdir(top):
            out.append(f'forbidden include {needle} in {folder}: no folder {top}')
            continue
        for dirpath, _, files in os.walk(top):
            for f in sorted(files):
                if not f.endswith(('.h', '.cc')):
                    continue
                path = os.path.join(dirpath, f)
                with open(path, encoding='utf-8') as src:
                    for n, line in enumerate(src, 1):
                        if line.lstrip().startswith('#include') and needle in line:
                            out.append(f'forbidden include {os.path.relpath(path, root)}:{n}: '
                                       f'{line.strip()}: {why}')
    return out


def third_party(name):
    for prefix, shown in (('Vulkan::', 'Vulkan'), ('opencv_', 'OpenCV'), ('Boost::', 'Boost'),
                          ('protobuf::', 'protobuf'), ('PkgConfig::LIBV4L2', 'libv4l2'),
                          ('PkgConfig::WAYLAND_CLIENT', 'libwayland-client'),
                          ('PkgConfig::', None), ('ZLIB::', 'zlib'), ('Eigen3::', 'Eigen'),
                          ('Threads::', None), ('Ceres::', 'Ceres'), ('ceres', 'Ceres'),
                          ('yaml-cpp', 'yaml-cpp'), ('gdcm', 'GDCM')):
        if name.startswith(prefix):
            return shown if shown else name.split('::')[-1].lower()
    return name


def render(graph):
    """README.md's table: one row per library, lowest folders first."""
    depth = {}

    def level(name):
        if name not in depth:
            depth[name] = 0  # a cycle (reported elsewhere) cannot recurse forever
            deps = [d for d in links(graph, name) if d in graph]
            depth[name] = 1 + max((level(d) for d in deps), default=-1)
        return depth[name]

    # Folders in dependency order (a folder after every folder it links),
    # ties broken by the deepest library they hold, then by name.
    folder_level, after = {}, {}
    for name, (kind, folder, _, _) in graph.items():
        folder_level[folder] = max(folder_level.get(folder, 0), level(name))
        after.setdefault(folder, set())
    for (a, b) in folder_edges(graph):
        after[a].add(b)
    order = []
    while len(order) < len(after):
        ready = [f for f in after if f not in order and after[f] <= set(order)]
        if not ready:  # a cycle: reported by problems(); list the rest as they come
            ready = [f for f in after if f not in order]
        order.append(min(ready, key=lambda f: (folder_level[f], f)))
    rank = {f: i for i, f in enumerate(order)}
    rows = sorted((n for n, v in graph.items() if v[0] == 'library'),
                  key=lambda n: (rank[graph[n][1]], level(n), n))
    lines = ['| folder | library | links (cvbar; *private*) | third-party |',
             '|---|---|---|---|']
    for name in rows:
        kind, folder, public, private = graph[name]
        ours = [d for d in public if d in graph] + [f'*{d}*' for d in private if d in graph]
        theirs = []
        for d in public + private:
            # cvbar_* targets outside the graph are a library's own private
            # include surfaces (cvbar_poseclient_impl), not layers.
            if d not in graph and not d.startswith('cvbar_'):
                shown = third_party(d)
                if shown not in theirs:
                    theirs.append(shown)
        programs = sorted(n for n, v in graph.items()
                          if v[0] == 'program' and v[1] == folder and name in links(graph, n))
        label = f'`{name}`' + (f' → {", ".join(programs)}' if programs else '')
        lines.append(f'| `{folder}` | {label} | {", ".join(ours) or "—"} | '
                     f'{", ".join(theirs) or "—"} |')
    return '\n'.join(lines) + '\n'


def self_test():
    g = {
        'cvbar_base': ('library', 'server/base', [], []),
        'cvbar_a': ('library', 'a', ['cvbar_base', 'cvbar_b'], []),
        'cvbar_b': ('library', 'b', [], ['cvbar_c']),
        'cvbar_c': ('library', 'a', ['Vulkan::Vulkan'], []),
        'cvbar_brick': ('library', 'b', ['cvbar_c'], []),
    }
    found = problems(g)
    want_cycle = any(p.startswith('folder cycle a -> b -> a') for p in found)
    want_edge = any(p.startswith('forbidden edge cvbar_brick -> Vulkan::Vulkan') for p in found)
    if not (want_cycle and want_edge):
        sys.exit('layer_graph self-test: the checker missed a known cycle or forbidden edge:\n' +
                 '\n'.join(found))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--graph', required=True)
    ap.add_argument('--readme', required=True)
    args = ap.parse_args()
    self_test()
    graph = read_graph(args.graph)
    bad = problems(graph) + include_problems(os.path.dirname(os.path.abspath(args.readme)))
    for p in bad:
        print(f'layer_graph: {p}', file=sys.stderr)
    table = render(graph)
    with open(args.readme, encoding='utf-8') as f:
        text = f.read()
    a = text.find(BEGIN)
    b = text.find(END)
    if a < 0 or b < a:
        print(f'{args.readme}: no "{BEGIN} ... {END}" block for the layer table', file=sys.stderr)
        return 1
    start = text.index('\n', a) + 1
    if text[start:b] != table:
        if os.environ.get('CVBAR_UPDATE_DOCS') == '1':
            tmp = args.readme + '.tmp'
            with open(tmp, 'w', encoding='utf-8') as f:
                f.write(text[:start] + table + text[b:])
            os.replace(tmp, args.readme)
            print(f'layer_graph: rewrote the table in {args.readme}')
        else:
            print(f'{args.readme}: the layer table differs from the build\'s layer graph; '
                  'regenerate it with CVBAR_UPDATE_DOCS=1 ctest --test-dir build -R docs/layer_graph',
                  file=sys.stderr)
            bad.append('table')
    if not bad:
        print(f'layer_graph: {len(graph)} targets, '
              f'{len({v[1] for v in graph.values()})} folders, no cycle, no forbidden edge')
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())
