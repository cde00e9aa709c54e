/* pp_r2r.core._steps, the compiled core: Algorithm 1 and Eq. 2-3 for one deleted step, and the
 * graph of a connectivity file read from its bytes (see pp_r2r/core/compiled.py).
 *
 * The same answers, float for float, as the pure-Python code it stands in for
 * (Perturber._evaluate and _step in perturb.py, Search and bridges in search.py, parse_scan in
 * graph.py), which stays the reference: tests/test_compiled.py runs both on every path of the
 * R2R splits, on the 90 connectivity files and on random graphs and files, and the build's
 * byte-identity checks (tests/reference_outputs.py) hold with or without it. What makes the
 * answers identical:
 *
 * - Dijkstra settles nodes in the order of heapq on (distance, push counter, node): the counter
 *   makes every key distinct, so any binary heap pops them in the same order; neighbours are
 *   relaxed in adjacency-list order, the graph's insertion order.
 * - Distances are sums of the same doubles in the same order; the new path's length is the
 *   exactly rounded sum of the same lengths (as math.fsum, which is called where an input is
 *   not finite); the nearest alternative neighbour is math.dist's value (it is called).
 * - A step's answer depends only on its edge and its rejoin candidates, and a resumed search
 *   never changes what an earlier query settled, so the answer is the same whenever it is asked:
 *   no per-step memo is needed here (the Python code keeps one to save its own time).
 *
 * A Core holds one scan: adjacency in compressed rows, its bridges (one depth-first search),
 * and per directed edge that some path cut, its resumable search and nearest alternative.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    double d;
    long long c;
    int x;
} Item;

typedef struct {
    int i, j;
    double *dist, *pred_w;
    int *pred;
    char *done;
    Item *heap;
    Py_ssize_t len, cap;
    long long counter;
} Search;

enum { REJOIN = 0, LOCAL_DETOUR = 1, REPLAN = 2 };

typedef struct {
    PyObject_HEAD
    int n;
    int *start, *nbr; /* node x's row: nbr[start[x] .. start[x + 1]) */
    double *w;
    PyObject *nodes, *index, *positions; /* a list, a dict name -> index, a list */
    int has_positions, has_radius, policy;
    double radius;
    int *cut_lo, *cut_hi, *order; /* per directed edge: its bridge's side, lo -1 if none */
    char *cut_inside;
    char *alt_known; /* per directed edge: 0 unknown, 1 no other neighbour, 2 alt[k] */
    double *alt;
    Search **searches; /* per directed edge */
    int *mark, stamp;
    /* what perturb.py hands over (pp_r2r.core.compiled.core): the rejection reasons, the
     * Perturbation type, math.fsum, math.dist and LENGTH_TOL, each defined once, in Python */
    PyObject *unreachable, *outside, *walked, *fsum, *dist;
    PyTypeObject *perturbation;
    double tol;
} Core;

/* ---- the heap: heapq's order on (d, c) ---------------------------------------------------- */

static inline int before(const Item *a, const Item *b) {
    return a->d < b->d || (a->d == b->d && a->c < b->c);
}

static int push(Search *s, double d, int x) {
    if (s->len == s->cap) {
        Py_ssize_t cap = s->cap ? 2 * s->cap : 16;
        Item *h = PyMem_Realloc(s->heap, cap * sizeof(Item));
        if (h == NULL) {
            PyErr_NoMemory();
            return -1;
        }
        s->heap = h;
        s->cap = cap;
    }
    Item it = {d, s->counter++, x};
    Py_ssize_t k = s->len++;
    while (k > 0) {
        Py_ssize_t up = (k - 1) / 2;
        if (!before(&it, &s->heap[up]))
            break;
        s->heap[k] = s->heap[up];
        k = up;
    }
    s->heap[k] = it;
    return 0;
}

static Item pop(Search *s) {
    Item top = s->heap[0], last = s->heap[--s->len];
    Py_ssize_t k = 0, n = s->len;
    for (;;) {
        Py_ssize_t c = 2 * k + 1;
        if (c >= n)
            break;
        if (c + 1 < n && before(&s->heap[c + 1], &s->heap[c]))
            c++;
        if (!before(&s->heap[c], &last))
            break;
        s->heap[k] = s->heap[c];
        k = c;
    }
    if (n)
        s->heap[k] = last;
    return top;
}

/* ---- the searches ------------------------------------------------------------------------ */

static void search_free(Search *s) {
    if (s == NULL)
        return;
    PyMem_Free(s->dist);
    PyMem_Free(s->pred_w);
    PyMem_Free(s->pred);
    PyMem_Free(s->done);
    PyMem_Free(s->heap);
    PyMem_Free(s);
}

static Search *search_new(int n, int i, int j) {
    Search *s = PyMem_Calloc(1, sizeof(Search));
    if (s == NULL)
        return (Search *)PyErr_NoMemory();
    s->i = i;
    s->j = j;
    s->dist = PyMem_Malloc(n * sizeof(double));
    s->pred_w = PyMem_Calloc(n, sizeof(double));
    s->pred = PyMem_Malloc(n * sizeof(int));
    s->done = PyMem_Calloc(n, 1);
    if (!s->dist || !s->pred_w || !s->pred || !s->done) {
        search_free(s);
        return (Search *)PyErr_NoMemory();
    }
    for (int x = 0; x < n; x++) {
        s->dist[x] = INFINITY;
        s->pred[x] = -1;
    }
    s->dist[i] = 0.0;
    if (push(s, 0.0, i) < 0) {
        search_free(s);
        return NULL;
    }
    return s;
}

/* Whether (a, b) is the edge (i, j), in either direction. */
static inline int same_edge(int a, int b, int i, int j) {
    return (a == i && b == j) || (a == j && b == i);
}

/* Search.nearest: the distance of the nearest target, with every target within TOL of it
 * settled. Returns 1 (and *best) or 0 when none is reachable, -1 on error. */
static int nearest(Core *c, Search *s, const int *targets, int nt, double *best) {
    int found = 0;
    if (s->done[s->i]) {
        for (int k = 0; k < nt; k++) {
            int t = targets[k];
            if (s->done[t] && (!found || s->dist[t] < *best)) {
                *best = s->dist[t];
                found = 1;
            }
        }
        if (found && (s->len == 0 || s->heap[0].d > *best + c->tol))
            return 1;
    }
    double limit = found ? *best + c->tol : INFINITY;
    if (c->stamp == INT_MAX) { /* a mark per query: start again before it wraps */
        memset(c->mark, 0, c->n * sizeof(int));
        c->stamp = 0;
    }
    int stamp = ++c->stamp;
    for (int k = 0; k < nt; k++)
        c->mark[targets[k]] = stamp;
    int i = s->i, j = s->j;
    while (s->len && s->heap[0].d <= limit) {
        Item it = pop(s);
        int x = it.x;
        if (s->done[x])
            continue;
        s->done[x] = 1;
        if (!found && c->mark[x] == stamp) {
            *best = it.d;
            found = 1;
            limit = it.d + c->tol;
        }
        for (int k = c->start[x]; k < c->start[x + 1]; k++) {
            int y = c->nbr[k];
            if (same_edge(x, y, i, j) || s->done[y])
                continue;
            double nd = it.d + c->w[k];
            if (nd < s->dist[y]) {
                s->dist[y] = nd;
                s->pred[y] = x;
                s->pred_w[y] = c->w[k];
                if (push(s, nd, y) < 0)
                    return -1;
            }
        }
    }
    return found;
}

/* ---- the graph --------------------------------------------------------------------------- */

static int edge_at(Core *c, int i, int j) {
    for (int k = c->start[i]; k < c->start[i + 1]; k++)
        if (c->nbr[k] == j)
            return k;
    return -1;
}

/* search.bridges: Tarjan's low-link test in the same depth-first order; per directed edge the
 * interval of preorder numbers of one side (see the Python docstring). */
static int find_bridges(Core *c) {
    int n = c->n, count = 0;
    int *low = PyMem_Calloc(n, sizeof(int)), *node = PyMem_Malloc(n * sizeof(int));
    int *parent = PyMem_Malloc(n * sizeof(int)), *next = PyMem_Malloc(n * sizeof(int));
    if (!low || !node || !parent || !next) {
        PyMem_Free(low), PyMem_Free(node), PyMem_Free(parent), PyMem_Free(next);
        PyErr_NoMemory();
        return -1;
    }
    int *order = c->order;
    for (int root = 0; root < n; root++) {
        if (order[root])
            continue;
        order[root] = low[root] = ++count;
        int top = 0;
        node[0] = root, parent[0] = -1, next[0] = c->start[root];
        while (top >= 0) {
            int x = node[top], p = parent[top], descended = 0;
            while (next[top] < c->start[x + 1]) {
                int y = c->nbr[next[top]++];
                if (y == p || y == x)
                    continue;
                if (order[y]) {
                    if (order[y] < low[x])
                        low[x] = order[y];
                } else {
                    order[y] = low[y] = ++count;
                    top++;
                    node[top] = y, parent[top] = x, next[top] = c->start[y];
                    descended = 1;
                    break;
                }
            }
            if (descended)
                continue;
            top--;
            if (p >= 0) {
                if (low[x] < low[p])
                    low[p] = low[x];
                if (low[x] > order[p]) {
                    int a = edge_at(c, x, p), b = edge_at(c, p, x);
                    c->cut_lo[a] = c->cut_lo[b] = order[x];
                    c->cut_hi[a] = c->cut_hi[b] = count + 1;
                    c->cut_inside[a] = 1;
                    c->cut_inside[b] = 0;
                }
            }
        }
    }
    PyMem_Free(low), PyMem_Free(node), PyMem_Free(parent), PyMem_Free(next);
    return 0;
}

/* Perturber._reaches: some target lies on v_t's side of the edge (always, unless a bridge). */
static int reaches(Core *c, int k, const int *targets, int nt) {
    if (c->cut_lo[k] < 0)
        return 1;
    int lo = c->cut_lo[k], hi = c->cut_hi[k], inside = c->cut_inside[k];
    for (int q = 0; q < nt; q++) {
        int o = c->order[targets[q]];
        if ((lo <= o && o < hi) == inside)
            return 1;
    }
    return 0;
}

/* Perturber._alternative: math.dist from v_{t+1} to the nearest other neighbour of v_t.
 * Returns 1 (and *alt), 0 for none, -1 on error. */
static int alternative(Core *c, int k, int i, int j, double *alt) {
    if (!c->alt_known[k]) {
        int found = 0;
        double best = 0.0;
        PyObject *q = PyList_GET_ITEM(c->positions, j);
        for (int e = c->start[i]; e < c->start[i + 1]; e++) {
            if (c->nbr[e] == j)
                continue;
            PyObject *p = PyList_GET_ITEM(c->positions, c->nbr[e]);
            PyObject *pq[2] = {p, q};
            PyObject *d = PyObject_Vectorcall(c->dist, pq, 2, NULL);
            if (d == NULL)
                return -1;
            double v = PyFloat_AsDouble(d);
            Py_DECREF(d);
            if (v == -1.0 && PyErr_Occurred())
                return -1;
            if (!found || v < best)
                best = v;
            found = 1;
        }
        c->alt[k] = best;
        c->alt_known[k] = found ? 2 : 1;
    }
    *alt = c->alt[k];
    return c->alt_known[k] == 2;
}

/* ---- lengths ----------------------------------------------------------------------------- */

/* math.fsum of n finite doubles, the exactly rounded sum: Shewchuk's partials, added up from
 * the largest and rounded half-even across them, as CPython's math.fsum does. 0 where an input
 * is not finite or a partial overflows (the caller then calls math.fsum), else 1. */
static int exact_sum(const double *v, Py_ssize_t n, double *out) {
    double small[64], *p = n < 64 ? small : PyMem_Malloc((n + 1) * sizeof(double));
    if (p == NULL) {
        PyErr_NoMemory();
        return -1;
    }
    Py_ssize_t m = 0;
    int ok = 1;
    for (Py_ssize_t k = 0; k < n && ok; k++) {
        double x = v[k];
        if (!isfinite(x)) {
            ok = 0;
            break;
        }
        Py_ssize_t i = 0;
        for (Py_ssize_t j = 0; j < m; j++) {
            double y = p[j];
            if (fabs(x) < fabs(y)) {
                double t = x;
                x = y;
                y = t;
            }
            double hi = x + y, lo = y - (hi - x);
            if (lo != 0.0)
                p[i++] = lo;
            x = hi;
        }
        m = i;
        if (x != 0.0) {
            if (!isfinite(x))
                ok = 0;
            else
                p[m++] = x;
        }
    }
    double hi = 0.0, lo = 0.0;
    if (ok && m > 0) {
        hi = p[--m];
        while (m > 0) { /* add from the top while the sum is exact */
            double x = hi, y = p[--m];
            hi = x + y;
            lo = y - (hi - x);
            if (lo != 0.0)
                break;
        }
        /* half-even rounding across partials: the rest has lo's sign, so hi is too small */
        if (m > 0 && ((lo < 0.0 && p[m - 1] < 0.0) || (lo > 0.0 && p[m - 1] > 0.0))) {
            double y = lo * 2.0, x = hi + y;
            if (y == x - hi)
                hi = x;
        }
    }
    if (p != small)
        PyMem_Free(p);
    *out = hi;
    return ok;
}

/* fsum(lengths): exact_sum, for the tests (math.fsum where exact_sum leaves it). */
static PyObject *fsum(PyObject *self, PyObject *seq) {
    PyObject *fast = PySequence_Fast(seq, "fsum() needs a sequence");
    if (fast == NULL)
        return NULL;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(fast);
    double *v = PyMem_Malloc((n + 1) * sizeof(double)), total = 0.0;
    int ok = v == NULL ? (PyErr_NoMemory(), -1) : 1;
    for (Py_ssize_t k = 0; ok > 0 && k < n; k++) {
        v[k] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(fast, k));
        if (v[k] == -1.0 && PyErr_Occurred())
            ok = -1;
    }
    if (ok > 0)
        ok = exact_sum(v, n, &total);
    PyMem_Free(v);
    Py_DECREF(fast);
    if (ok < 0)
        return NULL;
    if (ok == 0)
        Py_RETURN_NONE;
    return PyFloat_FromDouble(total);
}

/* ---- Core -------------------------------------------------------------------------------- */

static void Core_dealloc(Core *c) {
    if (c->searches) {
        for (int k = 0; k < c->start[c->n]; k++)
            search_free(c->searches[k]);
    }
    PyMem_Free(c->searches);
    PyMem_Free(c->start), PyMem_Free(c->nbr), PyMem_Free(c->w);
    PyMem_Free(c->cut_lo), PyMem_Free(c->cut_hi), PyMem_Free(c->cut_inside);
    PyMem_Free(c->order), PyMem_Free(c->alt_known), PyMem_Free(c->alt), PyMem_Free(c->mark);
    Py_XDECREF(c->nodes), Py_XDECREF(c->index), Py_XDECREF(c->positions);
    Py_XDECREF(c->unreachable), Py_XDECREF(c->outside), Py_XDECREF(c->walked);
    Py_XDECREF(c->fsum), Py_XDECREF(c->dist), Py_XDECREF(c->perturbation);
    Py_TYPE(c)->tp_free((PyObject *)c);
}

static int as_index(PyObject *o, int n, int *out) {
    long v = PyLong_AsLong(o);
    if (v == -1 && PyErr_Occurred())
        return -1;
    if (v < 0 || v >= n) {
        PyErr_Format(PyExc_ValueError, "node index %ld out of range", v);
        return -1;
    }
    *out = (int)v;
    return 0;
}

/* Core(context, nodes, index, adj, positions, has_positions, radius, policy): context is
 * (unreachable, outside, walked, Perturbation, fsum, dist, tol); adj[x] the list of (y, length)
 * of node x, as Perturber keeps it; radius None or a float; policy 0, 1 or 2 (POLICIES). */
static PyObject *Core_new(PyTypeObject *type, PyObject *args, PyObject *kw) {
    PyObject *nodes, *index, *adj, *positions, *radius, *u, *o, *w, *t, *f, *d;
    int has_positions, policy;
    double tol;
    if (!PyArg_ParseTuple(args, "(OOOO!OOd)O!O!O!O!pOi", &u, &o, &w, &PyType_Type, &t, &f, &d,
                          &tol, &PyList_Type, &nodes, &PyDict_Type, &index, &PyList_Type, &adj,
                          &PyList_Type, &positions, &has_positions, &radius, &policy))
        return NULL;
    if (!PyType_IsSubtype((PyTypeObject *)t, &PyTuple_Type)) {
        PyErr_SetString(PyExc_TypeError, "Perturbation must be a tuple type");
        return NULL;
    }
    Py_ssize_t n = PyList_GET_SIZE(adj);
    if (PyList_GET_SIZE(nodes) != n || PyList_GET_SIZE(positions) != n || n >= INT_MAX / 2) {
        PyErr_SetString(PyExc_ValueError, "nodes, adj and positions differ in length");
        return NULL;
    }
    Core *c = (Core *)type->tp_alloc(type, 0);
    if (c == NULL)
        return NULL;
    c->n = (int)n;
    c->unreachable = Py_NewRef(u), c->outside = Py_NewRef(o), c->walked = Py_NewRef(w);
    c->perturbation = (PyTypeObject *)Py_NewRef(t);
    c->fsum = Py_NewRef(f), c->dist = Py_NewRef(d), c->tol = tol;
    Py_INCREF(nodes), Py_INCREF(index), Py_INCREF(positions);
    c->nodes = nodes, c->index = index, c->positions = positions;
    c->has_positions = has_positions;
    c->policy = policy;
    if (radius != Py_None) {
        c->has_radius = 1;
        c->radius = PyFloat_AsDouble(radius);
        if (c->radius == -1.0 && PyErr_Occurred())
            goto fail;
    }
    c->start = PyMem_Calloc(n + 1, sizeof(int));
    if (c->start == NULL)
        goto nomem;
    for (Py_ssize_t x = 0; x < n; x++) {
        PyObject *row = PyList_GET_ITEM(adj, x);
        if (!PyList_Check(row)) {
            PyErr_SetString(PyExc_TypeError, "adj rows must be lists");
            goto fail;
        }
        c->start[x + 1] = c->start[x] + (int)PyList_GET_SIZE(row);
    }
    int m = c->start[n];
    c->nbr = PyMem_Malloc((m + 1) * sizeof(int));
    c->w = PyMem_Malloc((m + 1) * sizeof(double));
    c->cut_lo = PyMem_Malloc((m + 1) * sizeof(int));
    c->cut_hi = PyMem_Malloc((m + 1) * sizeof(int));
    c->cut_inside = PyMem_Calloc(m + 1, 1);
    c->alt_known = PyMem_Calloc(m + 1, 1);
    c->alt = PyMem_Calloc(m + 1, sizeof(double));
    c->searches = PyMem_Calloc(m + 1, sizeof(Search *));
    c->order = PyMem_Calloc(n + 1, sizeof(int));
    c->mark = PyMem_Calloc(n + 1, sizeof(int));
    if (!c->nbr || !c->w || !c->cut_lo || !c->cut_hi || !c->cut_inside || !c->alt_known ||
        !c->alt || !c->searches || !c->order || !c->mark)
        goto nomem;
    for (Py_ssize_t x = 0; x < n; x++) {
        PyObject *row = PyList_GET_ITEM(adj, x);
        for (Py_ssize_t q = 0; q < PyList_GET_SIZE(row); q++) {
            PyObject *pair = PyList_GET_ITEM(row, q);
            int k = c->start[x] + (int)q;
            if (!PyTuple_Check(pair) || PyTuple_GET_SIZE(pair) != 2) {
                PyErr_SetString(PyExc_TypeError, "adj entries must be (node, length) pairs");
                goto fail;
            }
            if (as_index(PyTuple_GET_ITEM(pair, 0), c->n, &c->nbr[k]) < 0)
                goto fail;
            c->w[k] = PyFloat_AsDouble(PyTuple_GET_ITEM(pair, 1));
            if (c->w[k] == -1.0 && PyErr_Occurred())
                goto fail;
            c->cut_lo[k] = -1;
        }
    }
    if (find_bridges(c) < 0)
        goto fail;
    return (PyObject *)c;
nomem:
    PyErr_NoMemory();
fail:
    Py_DECREF(c);
    return NULL;
}

/* One step's answer (Perturber._step): 0 deletable (the search, the target's offset, the
 * alternative), 1 goal unreachable, 2 outside the radius, -1 on error. */
static int answer(Core *c, int i, int j, const int *targets, int nt, Search **out, int *offset,
                  int *has_alt, double *alt) {
    int k = edge_at(c, i, j);
    if (!reaches(c, k, targets, nt))
        return 1;
    *has_alt = 0;
    if (c->has_positions && (*has_alt = alternative(c, k, i, j, alt)) < 0)
        return -1;
    if (c->has_radius && (!*has_alt || !(*alt < c->radius)))
        return 2;
    Search *s = c->searches[k];
    if (s == NULL && (s = c->searches[k] = search_new(c->n, i, j)) == NULL)
        return -1;
    double best = 0.0;
    int found = nearest(c, s, targets, nt, &best);
    if (found < 0)
        return -1;
    if (!found) { /* cannot happen: a reachable target was found above */
        PyErr_SetString(PyExc_RuntimeError, "no rejoin candidate reached");
        return -1;
    }
    double limit = best + c->tol;
    for (*offset = 0; *offset < nt && !(s->dist[targets[*offset]] <= limit); ++*offset)
        ;
    *out = s;
    return 0;
}

/* The Perturbation of a deletable step whose search s reaches targets[offset] = path[best];
 * w[k] is the length of the path's step k. */
static PyObject *perturbation(Core *c, PyObject **path, Py_ssize_t L, const double *w,
                              int step, int best, Search *s, int target, int has_alt,
                              double alt) {
    PyObject *result = NULL, *detour = NULL, *newpath = NULL, *total = NULL;
    PyObject *fields = NULL, *edge = NULL, *d = NULL, *a = NULL, *st = NULL, *bi = NULL;
    Py_ssize_t hops = 0;
    for (int x = target; x != s->i; x = s->pred[x])
        hops++;
    Py_ssize_t nlen = step + hops + (L - 1 - best);
    double small[64], *lengths = nlen < 64 ? small : PyMem_Malloc(nlen * sizeof(double));
    detour = PyTuple_New(hops + 1);
    newpath = PyTuple_New(step + hops + 1 + (L - best - 1));
    if (!detour || !newpath || !lengths) {
        if (!lengths)
            PyErr_NoMemory();
        goto done;
    }
    Py_ssize_t q = hops;
    for (int x = target;; x = s->pred[x], q--) {
        PyObject *name = PyList_GET_ITEM(c->nodes, x);
        Py_INCREF(name);
        PyTuple_SET_ITEM(detour, q, name);
        if (q > 0)
            lengths[step + q - 1] = s->pred_w[x];
        if (x == s->i)
            break;
    }
    for (Py_ssize_t k = 0; k < step; k++) {
        Py_INCREF(path[k]);
        PyTuple_SET_ITEM(newpath, k, path[k]);
        lengths[k] = w[k];
    }
    for (Py_ssize_t k = 0; k <= hops; k++) {
        PyObject *name = PyTuple_GET_ITEM(detour, k);
        Py_INCREF(name);
        PyTuple_SET_ITEM(newpath, step + k, name);
    }
    for (Py_ssize_t k = best + 1; k < L; k++) {
        Py_INCREF(path[k]);
        PyTuple_SET_ITEM(newpath, step + hops + (k - best), path[k]);
    }
    for (Py_ssize_t k = best; k < L - 1; k++)
        lengths[step + hops + (k - best)] = w[k];
    double sum;
    int ok = exact_sum(lengths, nlen, &sum);
    if (ok < 0)
        goto done;
    if (ok) {
        total = PyFloat_FromDouble(sum);
    } else { /* a length that is not finite: math.fsum says what it makes of it */
        PyObject *list = PyList_New(nlen);
        for (Py_ssize_t k = 0; list && k < nlen; k++)
            PyList_SET_ITEM(list, k, PyFloat_FromDouble(lengths[k]));
        total = list ? PyObject_CallOneArg(c->fsum, list) : NULL;
        Py_XDECREF(list);
    }
    edge = PyTuple_Pack(2, path[step], path[step + 1]);
    d = PyFloat_FromDouble(s->dist[target]);
    a = has_alt ? PyFloat_FromDouble(alt) : Py_NewRef(Py_None);
    st = PyLong_FromLong(step);
    bi = PyLong_FromLong(best);
    if (!total || !edge || !d || !a || !st || !bi)
        goto done;
    fields = PyTuple_Pack(9, st, edge, bi, path[best], detour, d, newpath, total, a);
    if (fields == NULL)
        goto done;
    /* tuple.__new__(Perturbation, fields), as the NamedTuple's own __new__ does */
    PyObject *wrapped = PyTuple_Pack(1, fields);
    if (wrapped != NULL) {
        result = PyTuple_Type.tp_new(c->perturbation, wrapped, NULL);
        Py_DECREF(wrapped);
    }
done:
    if (lengths != small)
        PyMem_Free(lengths);
    Py_XDECREF(detour), Py_XDECREF(newpath), Py_XDECREF(total);
    Py_XDECREF(fields), Py_XDECREF(edge), Py_XDECREF(d), Py_XDECREF(a), Py_XDECREF(st);
    Py_XDECREF(bi);
    return result;
}

/* Core.evaluate(path, steps): Perturber._evaluate, ([(reason, Perturbation or None)], ws).
 * KeyError when the path leaves the graph (the caller says where). */
static PyObject *Core_evaluate(Core *c, PyObject *args) {
    PyObject *path_obj, *steps_obj = Py_None;
    if (!PyArg_ParseTuple(args, "O|O", &path_obj, &steps_obj))
        return NULL;
    PyObject *seq = PySequence_Fast(path_obj, "path must be a sequence");
    if (seq == NULL)
        return NULL;
    PyObject *steps = NULL, *ws = NULL, *out = NULL, *result = NULL;
    Py_ssize_t L = PySequence_Fast_GET_SIZE(seq);
    PyObject **path = PySequence_Fast_ITEMS(seq);
    int *idx = PyMem_Malloc((L + 1) * sizeof(int));
    double *w = PyMem_Malloc((L + 1) * sizeof(double));
    if (idx == NULL || w == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t k = 0; k < L; k++) {
        PyObject *v = PyDict_GetItemWithError(c->index, path[k]);
        if (v == NULL) {
            if (!PyErr_Occurred())
                PyErr_SetObject(PyExc_KeyError, path[k]);
            goto done;
        }
        if (as_index(v, c->n, &idx[k]) < 0)
            goto done;
    }
    ws = PyList_New(L > 0 ? L - 1 : 0);
    if (ws == NULL)
        goto done;
    for (Py_ssize_t k = 0; k + 1 < L; k++) {
        int e = edge_at(c, idx[k], idx[k + 1]);
        if (e < 0) {
            PyErr_SetString(PyExc_KeyError, "not an edge");
            goto done;
        }
        w[k] = c->w[e];
        PyObject *length = PyFloat_FromDouble(w[k]);
        if (length == NULL)
            goto done;
        PyList_SET_ITEM(ws, k, length);
    }
    int last = (int)L - 1, simple = 1;
    for (int a = 0; a < L && simple; a++)
        for (int b = a + 1; b < L; b++)
            if (idx[a] == idx[b]) {
                simple = 0;
                break;
            }
    if (steps_obj != Py_None && !(steps = PySequence_Fast(steps_obj, "steps must be a sequence")))
        goto done;
    Py_ssize_t ns = steps ? PySequence_Fast_GET_SIZE(steps) : (last > 0 ? last : 0);
    out = PyList_New(ns);
    if (out == NULL)
        goto done;
    for (Py_ssize_t q = 0; q < ns; q++) { /* every step when steps is None */
        long t = steps ? PyLong_AsLong(PySequence_Fast_GET_ITEM(steps, q)) : (long)q;
        if (t == -1 && PyErr_Occurred())
            goto done;
        if (t < 0 || t >= last) {
            PyErr_Format(PyExc_IndexError, "step %ld out of range for a path of %zd nodes", t,
                         L);
            goto done;
        }
        int step = (int)t, i = idx[step], j = idx[step + 1];
        PyObject *reason = NULL, *p = NULL;
        int walked = 0;
        for (int k = 0; !simple && k < step && !walked; k++)
            walked = same_edge(idx[k], idx[k + 1], i, j);
        if (walked) {
            reason = c->walked;
        } else {
            int first = step + 1; /* Perturber._candidates */
            if (!simple) {
                for (int k = last - 1; k > step; k--)
                    if (same_edge(idx[k], idx[k + 1], i, j)) {
                        first = k + 1;
                        break;
                    }
            }
            const int *targets = idx + first;
            int nt = (int)L - first;
            if (c->policy == LOCAL_DETOUR) {
                nt = 1;
            } else if (c->policy == REPLAN) {
                first = last, targets = idx + last, nt = 1;
            }
            Search *s = NULL;
            int offset = 0, has_alt = 0;
            double alt = 0.0;
            int r = answer(c, i, j, targets, nt, &s, &offset, &has_alt, &alt);
            if (r < 0)
                goto done;
            if (r == 1) {
                reason = c->unreachable;
            } else if (r == 2) {
                reason = c->outside;
            } else {
                p = perturbation(c, path, L, w, step, first + offset, s, targets[offset],
                                 has_alt, alt);
                if (p == NULL)
                    goto done;
            }
        }
        PyObject *pair = reason ? PyTuple_Pack(2, reason, Py_None) : PyTuple_Pack(2, Py_None, p);
        Py_XDECREF(p);
        if (pair == NULL)
            goto done;
        PyList_SET_ITEM(out, q, pair);
    }
    result = PyTuple_Pack(2, out, ws);
done:
    PyMem_Free(idx);
    PyMem_Free(w);
    Py_XDECREF(steps), Py_XDECREF(ws), Py_XDECREF(out);
    Py_DECREF(seq);
    return result;
}

/* Core.bridges(): (cuts, order) as search.bridges gives them, for the tests. */
static PyObject *Core_bridges(Core *c, PyObject *Py_UNUSED(ignored)) {
    PyObject *cuts = PyDict_New(), *order = PyList_New(c->n);
    if (!cuts || !order)
        goto fail;
    for (int x = 0; x < c->n; x++) {
        PyList_SET_ITEM(order, x, PyLong_FromLong(c->order[x]));
        for (int k = c->start[x]; k < c->start[x + 1]; k++) {
            if (c->cut_lo[k] < 0)
                continue;
            PyObject *key = Py_BuildValue("(ii)", x, c->nbr[k]);
            PyObject *val = Py_BuildValue("(iiO)", c->cut_lo[k], c->cut_hi[k],
                                          c->cut_inside[k] ? Py_True : Py_False);
            int bad = !key || !val || PyDict_SetItem(cuts, key, val) < 0;
            Py_XDECREF(key), Py_XDECREF(val);
            if (bad)
                goto fail;
        }
    }
    return Py_BuildValue("(NN)", cuts, order);
fail:
    Py_XDECREF(cuts), Py_XDECREF(order);
    return NULL;
}

static PyMethodDef Core_methods[] = {
    {"evaluate", (PyCFunction)Core_evaluate, METH_VARARGS,
     "evaluate(path, steps=None) -> ([(reason, Perturbation | None)], edge lengths)"},
    {"bridges", (PyCFunction)Core_bridges, METH_NOARGS,
     "bridges() -> (cuts, order), as pp_r2r.core.search.bridges"},
    {NULL},
};

static PyTypeObject CoreType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "pp_r2r.core._steps.Core",
    .tp_basicsize = sizeof(Core),
    .tp_dealloc = (destructor)Core_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Core(context, nodes, index, adj, positions, has_positions, radius, policy): "
              "one scan's Algorithm 1 and Eq. 2-3 (see pp_r2r.core.perturb.Perturber)",
    .tp_methods = Core_methods,
    .tp_new = Core_new,
};

/* ---- connectivity files ------------------------------------------------------------------ */

/* scan_bytes(data): what graph.parse_scan makes of a connectivity file, (nodes, positions,
 * edges, excluded), read straight from its bytes: the fields the graph needs are taken, the
 * others (visible, height, ...) only checked to be JSON. It answers None, and the Python code
 * (orjson, then the checks that name what is wrong) does it all again, for anything it does not
 * take on: a file that is not JSON, an item that fails a check, a string with an escape or a
 * byte beyond ASCII, a number too long or not finite, nesting deeper than 32, a pair of
 * viewpoints unobstructed one way only (the Python code records those). So where it answers,
 * orjson and the checks would have given the same graph. */

typedef struct {
    const char *p, *end;
} Cursor;

static inline void blank(Cursor *c) {
    while (c->p < c->end && (*c->p == ' ' || *c->p == '\n' || *c->p == '\r' || *c->p == '\t'))
        c->p++;
}

static inline int take(Cursor *c, char ch) {
    blank(c);
    if (c->p < c->end && *c->p == ch) {
        c->p++;
        return 1;
    }
    return 0;
}

#define WORD(c, w) word(c, w, sizeof(w) - 1)

static inline int word(Cursor *c, const char *w, size_t n) {
    if ((size_t)(c->end - c->p) < n || memcmp(c->p, w, n) != 0)
        return 0;
    c->p += n;
    return 1;
}

/* true or false: 1 or 0, -1 for anything else */
static inline int flag(Cursor *c) {
    blank(c);
    return WORD(c, "true") ? 1 : WORD(c, "false") ? 0 : -1;
}

/* A string of printable ASCII without escapes: its bytes [*s, *s + *n). */
static int plain_string(Cursor *c, const char **s, Py_ssize_t *n) {
    if (!take(c, '"'))
        return 0;
    const char *start = c->p;
    while (c->p < c->end && *c->p != '"') {
        unsigned char ch = (unsigned char)*c->p;
        if (ch < 0x20 || ch >= 0x7f || ch == '\\')
            return 0;
        c->p++;
    }
    if (c->p >= c->end)
        return 0;
    *s = start;
    *n = c->p - start;
    c->p++;
    return 1;
}

static inline int digits(Cursor *c) {
    const char *start = c->p;
    while (c->p < c->end && *c->p >= '0' && *c->p <= '9')
        c->p++;
    return c->p > start;
}

/* A JSON number (RFC 8259's grammar), as orjson reads it: an integer exactly (then as a float,
 * as float(int) rounds it; -0 is 0), other numbers correctly rounded. With out NULL only
 * checked to be one orjson reads (finite), without converting it where that is plain. */
static int number(Cursor *c, double *out) {
    blank(c);
    const char *start = c->p, *exponent = NULL;
    int integer = 1;
    if (c->p < c->end && *c->p == '-')
        c->p++;
    if (c->p < c->end && *c->p == '0')
        c->p++;
    else if (!digits(c))
        return 0;
    if (c->p < c->end && *c->p == '.') {
        c->p++;
        integer = 0;
        if (!digits(c))
            return 0;
    }
    if (c->p < c->end && (*c->p == 'e' || *c->p == 'E')) {
        c->p++;
        integer = 0;
        if (c->p < c->end && (*c->p == '+' || *c->p == '-'))
            c->p++;
        exponent = c->p;
        if (!digits(c))
            return 0;
    }
    char buf[40];
    Py_ssize_t n = c->p - start;
    if (n >= (Py_ssize_t)sizeof(buf) || (integer && n > 18))
        return 0; /* long integers are floats to orjson but ints to Python: leave them */
    if (out == NULL && (exponent == NULL || c->p - exponent <= 2))
        return 1; /* under 40 characters, an exponent of at most 99: finite, value not needed */
    memcpy(buf, start, n);
    buf[n] = '\0';
    char *stop;
    double v = PyOS_string_to_double(buf, &stop, NULL);
    if (v == -1.0 && PyErr_Occurred()) {
        PyErr_Clear();
        return 0;
    }
    if (stop != buf + n || !isfinite(v))
        return 0;
    if (out != NULL)
        *out = integer && v == 0.0 ? 0.0 : v;
    return 1;
}

static int skip_value(Cursor *c, int depth) {
    blank(c);
    if (c->p >= c->end || depth > 32)
        return 0;
    const char *s;
    Py_ssize_t n;
    switch (*c->p) {
    case '"':
        return plain_string(c, &s, &n);
    case 't':
        return WORD(c, "true");
    case 'f':
        return WORD(c, "false");
    case 'n':
        return WORD(c, "null");
    case '[':
        c->p++;
        if (take(c, ']'))
            return 1;
        do {
            blank(c); /* true and false at once: an array of them is most of a file */
            if (!WORD(c, "true") && !WORD(c, "false") && !skip_value(c, depth + 1))
                return 0;
        } while (take(c, ','));
        return take(c, ']');
    case '{':
        c->p++;
        if (take(c, '}'))
            return 1;
        do {
            if (!plain_string(c, &s, &n) || !take(c, ':') || !skip_value(c, depth + 1))
                return 0;
        } while (take(c, ','));
        return take(c, '}');
    default:
        return number(c, NULL);
    }
}

typedef struct {
    Py_ssize_t n, cap;
    PyObject **ids;     /* new references */
    char *included;
    double *xyz;        /* pose[3], pose[7], pose[11] of each item */
    Py_ssize_t *row;    /* where the item's unobstructed list starts in rows */
    Py_ssize_t *len;    /* and how long it is */
    char *rows;
    Py_ssize_t rows_len, rows_cap;
} Items;

static void items_free(Items *it) {
    for (Py_ssize_t i = 0; i < it->n; i++)
        Py_XDECREF(it->ids[i]);
    PyMem_Free(it->ids), PyMem_Free(it->included), PyMem_Free(it->xyz);
    PyMem_Free(it->row), PyMem_Free(it->len), PyMem_Free(it->rows);
}

static int items_grow(Items *it) {
    if (it->n < it->cap)
        return 1;
    Py_ssize_t cap = it->cap ? 2 * it->cap : 64;
    PyObject **ids = PyMem_Realloc(it->ids, cap * sizeof(PyObject *));
    if (ids) it->ids = ids;
    char *inc = PyMem_Realloc(it->included, cap);
    if (inc) it->included = inc;
    double *xyz = PyMem_Realloc(it->xyz, 3 * cap * sizeof(double));
    if (xyz) it->xyz = xyz;
    Py_ssize_t *row = PyMem_Realloc(it->row, cap * sizeof(Py_ssize_t));
    if (row) it->row = row;
    Py_ssize_t *len = PyMem_Realloc(it->len, cap * sizeof(Py_ssize_t));
    if (len) it->len = len;
    if (!ids || !inc || !xyz || !row || !len) {
        PyErr_NoMemory();
        return -1;
    }
    it->cap = cap;
    return 1;
}

static int push_flag(Items *it, char flag) {
    if (it->rows_len == it->rows_cap) {
        Py_ssize_t cap = it->rows_cap ? 2 * it->rows_cap : 4096;
        char *rows = PyMem_Realloc(it->rows, cap);
        if (rows == NULL) {
            PyErr_NoMemory();
            return -1;
        }
        it->rows = rows;
        it->rows_cap = cap;
    }
    it->rows[it->rows_len++] = flag;
    return 1;
}

enum { IMAGE_ID = 1, INCLUDED = 2, POSE = 4, UNOBSTRUCTED = 8 };

/* One viewpoint object into it: 1 taken, 0 not taken on, -1 error. */
static int read_item(Cursor *c, Items *it) {
    if (!take(c, '{') || items_grow(it) < 0)
        return PyErr_Occurred() ? -1 : 0;
    Py_ssize_t i = it->n;
    int seen = 0;
    it->ids[i] = NULL;
    it->row[i] = it->rows_len;
    it->len[i] = 0;
    if (take(c, '}'))
        return 0;
    do {
        const char *key;
        Py_ssize_t n;
        if (!plain_string(c, &key, &n) || !take(c, ':'))
            return 0;
        int field = n == 8 && !memcmp(key, "image_id", 8)       ? IMAGE_ID
                    : n == 8 && !memcmp(key, "included", 8)     ? INCLUDED
                    : n == 4 && !memcmp(key, "pose", 4)         ? POSE
                    : n == 12 && !memcmp(key, "unobstructed", 12) ? UNOBSTRUCTED
                                                                 : 0;
        if (field & seen)
            return 0; /* a repeated key: orjson keeps the last, leave it to the Python code */
        seen |= field;
        blank(c);
        if (field == IMAGE_ID) {
            const char *s;
            if (!plain_string(c, &s, &n))
                return 0;
            if ((it->ids[i] = PyUnicode_DecodeASCII(s, n, NULL)) == NULL)
                return -1;
            it->n = i + 1; /* from here its id is freed with the rest */
        } else if (field == INCLUDED) {
            int f = flag(c);
            if (f < 0)
                return 0;
            it->included[i] = (char)f;
        } else if (field == POSE) {
            double pose[16];
            if (!take(c, '['))
                return 0;
            for (int q = 0; q < 16; q++) /* the position is pose[3], pose[7], pose[11] */
                if ((q && !take(c, ',')) || !number(c, q % 4 == 3 && q < 12 ? &pose[q] : NULL))
                    return 0;
            if (!take(c, ']'))
                return 0;
            it->xyz[3 * i] = pose[3], it->xyz[3 * i + 1] = pose[7], it->xyz[3 * i + 2] = pose[11];
        } else if (field == UNOBSTRUCTED) {
            if (!take(c, '['))
                return 0;
            if (!take(c, ']')) {
                do {
                    int f = flag(c);
                    if (f < 0)
                        return 0;
                    if (push_flag(it, (char)f) < 0)
                        return -1;
                } while (take(c, ','));
                if (!take(c, ']'))
                    return 0;
            }
            it->len[i] = it->rows_len - it->row[i];
        } else if (!skip_value(c, 1)) {
            return 0;
        }
    } while (take(c, ','));
    if (!take(c, '}') || seen != (IMAGE_ID | INCLUDED | POSE | UNOBSTRUCTED))
        return 0;
    return 1;
}

static PyObject *scan_bytes(PyObject *self, PyObject *arg) {
    Py_buffer view;
    if (PyObject_GetBuffer(arg, &view, PyBUF_SIMPLE) < 0)
        return NULL;
    Cursor c = {view.buf, (const char *)view.buf + view.len};
    Items it = {0};
    PyObject *seen = NULL, *result = NULL, *nodes = NULL, *excluded = NULL;
    PyObject *positions = NULL, *edges = NULL;
    Py_ssize_t *at = NULL;
    int r = 1;
    if (!take(&c, '['))
        goto fallback;
    if (!take(&c, ']')) {
        do {
            if ((r = read_item(&c, &it)) <= 0)
                goto fallback_or_error;
        } while (take(&c, ','));
        if (!take(&c, ']'))
            goto fallback;
    }
    blank(&c);
    if (c.p != c.end)
        goto fallback;
    Py_ssize_t n = it.n;
    seen = PySet_New(NULL);
    nodes = PyList_New(0), excluded = PyList_New(0), positions = PyList_New(0);
    edges = PyList_New(0);
    at = PyMem_Malloc((n + 1) * sizeof(Py_ssize_t)); /* index among the included */
    if (!seen || !nodes || !excluded || !positions || !edges || !at)
        goto error;
    Py_ssize_t kept = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        if (it.len[i] != n)
            goto fallback;
        int dup = PySet_Contains(seen, it.ids[i]);
        if (dup < 0 || (dup == 0 && PySet_Add(seen, it.ids[i]) < 0))
            goto error;
        if (dup)
            goto fallback;
        if (it.included[i]) {
            at[i] = kept++;
            PyObject *xyz = Py_BuildValue("(ddd)", it.xyz[3 * i], it.xyz[3 * i + 1],
                                          it.xyz[3 * i + 2]);
            int bad = !xyz || PyList_Append(nodes, it.ids[i]) < 0 ||
                      PyList_Append(positions, xyz) < 0;
            Py_XDECREF(xyz);
            if (bad)
                goto error;
        } else {
            at[i] = -1;
            if (PyList_Append(excluded, it.ids[i]) < 0)
                goto error;
        }
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        if (at[i] < 0)
            continue;
        const char *from = it.rows + it.row[i];
        for (Py_ssize_t j = i + 1; j < n; j++) {
            if (at[j] < 0)
                continue;
            int there = from[j], back = it.rows[it.row[j] + i];
            if (there != back)
                goto fallback; /* one way only: the Python code records the pair */
            if (!there)
                continue;
            /* graph._distance: ((dx^2 + dy^2) + dz^2), each product rounded (volatile: never
             * fused into a multiply-add), then the square root */
            const double *p = it.xyz + 3 * i, *q = it.xyz + 3 * j;
            volatile double dx = p[0] - q[0], dy = p[1] - q[1], dz = p[2] - q[2];
            volatile double xx = dx * dx, yy = dy * dy, zz = dz * dz;
            volatile double sum = xx + yy;
            sum = sum + zz;
            PyObject *e = Py_BuildValue("(nnd)", at[i], at[j], sqrt(sum));
            if (e == NULL || PyList_Append(edges, e) < 0) {
                Py_XDECREF(e);
                goto error;
            }
            Py_DECREF(e);
        }
    }
    result = Py_BuildValue("(NNNN)", PyList_AsTuple(nodes), PyList_AsTuple(positions),
                           PyList_AsTuple(edges), PyFrozenSet_New(excluded));
    goto done;
fallback_or_error:
    if (r < 0)
        goto error;
fallback:
    result = Py_NewRef(Py_None);
    goto done;
error:
    result = NULL;
done:
    items_free(&it);
    PyMem_Free(at);
    Py_XDECREF(seen), Py_XDECREF(nodes), Py_XDECREF(excluded), Py_XDECREF(positions);
    Py_XDECREF(edges);
    PyBuffer_Release(&view);
    return result;
}

static PyMethodDef module_methods[] = {
    {"fsum", fsum, METH_O, "fsum(lengths) -> math.fsum(lengths), or None where it leaves it"},
    {"scan_bytes", scan_bytes, METH_O,
     "scan_bytes(data) -> (nodes, positions, edges, excluded) or None (see graph.parse_scan)"},
    {NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "pp_r2r.core._steps",
    "The compiled core: Algorithm 1 and Eq. 2-3 per step, connectivity files "
    "(see pp_r2r.core.compiled)",
    -1, module_methods,
};

PyMODINIT_FUNC PyInit__steps(void) {
    if (PyType_Ready(&CoreType) < 0)
        return NULL;
    PyObject *m = PyModule_Create(&module);
    if (m == NULL)
        return NULL;
    Py_INCREF(&CoreType);
    if (PyModule_AddObject(m, "Core", (PyObject *)&CoreType) < 0) {
        Py_DECREF(&CoreType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
