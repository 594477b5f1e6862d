#lang rosette
;; plans-py's Rosette 4 solver: answers sketch queries, one S-expression per line.
;;
;; `racket worker.rkt [Z3-PATH [TACTIC]]` runs the `main` submodule (what plans_py.synth.rosette_backend
;; starts, once per Python solver process): it prints (ready VERSION) and then answers every query line
;; read from stdin with one line (or, with a (limit N) field, up to N lines: see below):
;;   (sat FILL ...)   one FILL per sketch slot:  (block (A ...))  (if P (A ...) (A ...))  (while P NEG (A ...))
;;                    and for the nested slots  (while-seq P NEG (FILL ...))  (if-seq P (FILL ...) (FILL ...))
;;                    (repeat C (FILL ...))
;;   (unsat)
;;   (error "Racket's message")
;; A query is
;;   (query (actions A) (percepts P) (loop real | N) (sketch SLOT ...) (demos DEMO ...))
;;   SLOT = (block MAX) | (if BRANCH-MAX) | (while BODY-MAX)
;;        | (while-seq (SLOT ...)) | (if-seq (SLOT ...) (SLOT ...)) | (repeat (COUNT ...) (SLOT ...))
;;   the last three are the nested sketches (docs/synthesizer.md, "Nested sketches"): a while, an if or a
;;   REPEAT whose bodies are slot sequences; they need (loop real)
;;   DEMO = ((a0 a1 ... a_{n-1}) (b_0 b_1 ... b_{(n+1)P-1}))   actions; perceptions flattened row-major, 0/1
;; and optionally (exclude (FILL ...) ...): fillings, one FILL per slot as in a sat answer, that the answer
;; must differ from on some effective hole (a block's length or an action within it, a perception index,
;; a while negation), and optionally (limit N): the answer is then up to N lines, each a filling that
;; differs from the exclusions and from every line before it, ending early with (unsat) (or an error)
;; when no other filling exists. Every sat line is the least such filling in the canonical order
;; (`hole-key`, and plans_py.synth.backend's `canonical_key`), not z3's first model, so the answer is a
;; function of the query. One z3 answers the whole query: each further filling is one blocking clause
;; and one more descent on it (plans_py.synth.rosette_backend's `candidates`). The demonstrations join
;; the formula only as counterexamples (`answer-each`): a model is checked on the others first.
;; TACTIC, if given, becomes z3's tactic.default_tactic: the preprocessing that plans_py's z3 backend
;; also runs (plans_py.synth.backend.PREPROCESSING), several times faster on these formulas than z3's
;; default strategy (docs/synthesizer.md, "Backends").
;; The module also provides `answer` (a query to its answer) and `run-query` (configure z3, print the
;; answer line), which the files of `plans solve --emit-sketches` call; `raco test` runs `module+ test`.
;;
;; The encoding is hand-compiled, the same as plans_py/synth/z3_backend.py's: holes are symbolic
;; constants created once per query and shared by every demonstration and every loop iteration, but
;; the interpreter does not run on a symbolic position. It follows each demonstration's concrete trace
;; as a *set of positions*: reach[v], one symbolic Boolean per position v (v actions emitted so far),
;; says "the run can be at v". Perceptions and actions are therefore read from the trace directly and
;; only the holes are symbolic, which keeps the formulas small (a plain interpreter over a symbolic
;; position, check.rkt beside this file, answers the same queries far more slowly; the tests compare
;; them). A run must end exactly where the demonstration ends: reach[n] is asserted after the last slot.
;; With (loop real) a while loop re-checks its condition before every iteration until it is false; a
;; trace of n actions allows at most n + 1 checks (every iteration emits an action), so the unrolling
;; bound comes from the data, and a condition still true at the end of the trace makes that filling
;; infeasible, never a silent exit. With (loop N) the loop instead exits silently after N iterations,
;; as the original PLANS code's bounded loop did (its rosette/vizdoom_synthax/constructs.rkt).
;; A slot sequence maps a reach vector to a reach vector, so nested slots compose: an if-seq runs its
;; branch sequences on the two halves of the vector; a while-seq encodes its body once from every
;; visited position v alone, and a body run that ends at v again (an iteration emitting no action while
;; the condition holds: the DSL loops forever) reaches nothing, so that filling is infeasible; a repeat
;; applies its body min(COUNT, n + 1) times (after n + 1 iterations a run's position cannot change).

(require rosette/solver/smt/z3)

(provide answer answer-each run-query use-z3! serve fields field)

(struct block-hole (len acts))
(struct if-hole (percept then else))
(struct while-hole (percept neg body))
;; the nested slots: bodies are lists of holes
(struct seq-while-hole (percept neg body))
(struct seq-if-hole (percept then else))
(struct repeat-hole (count counts body))

(define (int-hole lo hi)
  (define-symbolic* h integer?)
  (assert (&& (<= lo h) (<= h hi)))
  h)

;; The interpreter asks the same small terms over and over, for every position of every
;; demonstration: (= hole k) for a concrete k, a perception hole on a perception row, a loop condition
;; on a row. Rosette would hand back the term it already has for each, but only after the work of
;; building and simplifying it again, which was a large share of a query's time; this cache, emptied
;; at every query, answers from a hash table instead. The first request still builds the term, in the
;; same order as without the cache, so the formula, and z3's answers, are exactly those without it.
(define term-cache (make-hash))
(define (cached key build) (hash-ref! term-cache key build))
(define (is h k) (cached (list '= h k) (lambda () (= h k))))

(define (make-block min-len max-len num-actions)
  (block-hole (int-hole min-len max-len)
              (for/list ([j max-len]) (int-hole 0 (- num-actions 1)))))

(define (make-hole slot num-actions num-percepts)
  (match slot
    [(list 'block n) (make-block 0 n num-actions)]
    [(list 'if b)
     (define h (if-hole (int-hole 0 (- num-percepts 1)) (make-block 0 b num-actions) (make-block 0 b num-actions)))
     (assert (>= (+ (block-hole-len (if-hole-then h)) (block-hole-len (if-hole-else h))) 1))
     h]
    [(list 'while b)
     (define-symbolic* neg boolean?)
     (while-hole (int-hole 0 (- num-percepts 1)) neg (make-block 1 b num-actions))]
    [(list 'while-seq body)
     (define p (int-hole 0 (- num-percepts 1)))
     (define-symbolic* neg boolean?)
     (define hs (make-holes body num-actions num-percepts))
     (require-statement! (list (cons body hs)))
     (seq-while-hole p neg hs)]
    [(list 'if-seq then else)
     (define p (int-hole 0 (- num-percepts 1)))
     (define ths (make-holes then num-actions num-percepts))
     (define ehs (make-holes else num-actions num-percepts))
     (require-statement! (list (cons then ths) (cons else ehs)))
     (seq-if-hole p ths ehs)]
    [(list 'repeat counts body)
     (define-symbolic* c integer?)
     (assert (apply || (for/list ([k counts]) (= c k))))
     (define hs (make-holes body num-actions num-percepts))
     (require-statement! (list (cons body hs)))
     (repeat-hole c counts hs)]))

(define (make-holes slots num-actions num-percepts)
  (for/list ([slot slots]) (make-hole slot num-actions num-percepts)))

;; At least one of these (slots . holes) sequences is a non-empty DSL block. A control slot is always
;; one statement, so only sequences of blocks alone need the constraint.
(define (require-statement! seqs)
  (unless (for*/or ([seq seqs] [slot (car seq)]) (not (eq? (car slot) 'block)))
    (assert (>= (apply + (for*/list ([seq seqs] [h (cdr seq)]) (block-hole-len h))) 1))))

(define (nested-slot? slot)
  (match slot
    [(list (or 'while-seq 'if-seq 'repeat) _ ...) #t]
    [_ #f]))

;; The interpreter runs a sketch on one concrete trace over *sets of positions*: `reach` is a vector
;; of n + 1 symbolic Booleans, reach[v] meaning "the run is at position v" (v actions emitted so far).
;; Positions are concrete, so perceptions and actions are read from the trace directly and the only
;; symbolic values are the holes; Rosette folds the many #f entries away as it goes.

(define (empty-reach n) (make-vector (+ n 1) #f))

;; Whether a guard is the concrete #f (a position certainly not reached). Rosette lifts `eq?`, so
;; (eq? g #f) on a symbolic g is the term (! g), and `unless` on it would branch symbolically: the body
;; would then run under that path condition (vector writes inside it become conditional), which is
;; wrong for anything cached across calls. `term?` is not lifted.
(define (certainly-false? g) (and (not (term? g)) (not g)))

(define (join! out v guard)
  (vector-set! out v (|| (vector-ref out v) guard)))

;; Every way an action block of 0..N actions can run from a reachable v: length j, and its first j
;; holes equal to the demo's next j actions. A position certainly not reached (the concrete #f: after
;; the first block, most of them) is skipped, and a block that ends the sketch (`final?`) only needs
;; the runs that end where the demonstration ends: the terms of the others would never be asserted,
;; but building them was a large share of a query's time.
(define (step-block h reach acts n [final? #f])
  (define out (empty-reach n))
  (define len (block-hole-len h))
  (define holes (list->vector (block-hole-acts h)))
  (define N (vector-length holes))
  (for ([v (in-range (+ n 1))])
    (define r (vector-ref reach v))
    (unless (certainly-false? r)
      (let loop ([j 0] [m #t])
        (when (or (not final?) (= (+ v j) n))
          (join! out (+ v j) (&& r (is len j) m)))
        (when (and (< j N) (< (+ v j) n))
          (loop (+ j 1) (&& m (is (vector-ref holes j) (vector-ref acts (+ v j)))))))))
  out)

;; The value of a perception hole on one concrete perception vector.
(define (holds p row)
  (cached (list 'holds p row) (lambda () (apply || (for/list ([b row] [k (in-naturals)] #:when b) (is p k))))))

;; A while condition on one perception row: the percept, or its negation where neg holds.
(define (loop-cond p neg row)
  (cached (list 'cond p neg row) (lambda () (let ([x (holds p row)]) (|| (&& neg (! x)) (&& (! neg) x))))))

(define (step-if h reach acts rows n)
  (define p (if-hole-percept h))
  (define then-reach (for/vector ([r reach] [row rows]) (&& r (holds p row))))
  (define else-reach (for/vector ([r reach] [row rows]) (&& r (! (holds p row)))))
  (define a (step-block (if-hole-then h) then-reach acts n))
  (define b (step-block (if-hole-else h) else-reach acts n))
  (for/vector ([x a] [y b]) (|| x y)))

;; Real semantics: from each visited position the condition is checked; false exits there, true runs
;; the body (which must match and fit) and visits a later position. Positions only grow, so one pass
;; in increasing v computes every visit: at most n + 1 checks per demo, a bound given by the data.
;; A visit at n with the condition true cannot continue, so it reaches nothing: that filling is
;; infeasible rather than silently cut. With a bound (plans2020) visits are indexed by the iteration
;; count too, and after `bound` iterations the loop exits whatever the condition says.
(define (step-while h reach acts rows n bound)
  (define p (while-hole-percept h))
  (define neg (while-hole-neg h))
  (define body (while-hole-body h))
  (define len (block-hole-len body))
  (define holes (list->vector (block-hole-acts body)))
  (define B (vector-length holes))
  (define conds (for/vector ([row rows]) (loop-cond p neg row)))
  (define out (empty-reach n))
  (define (iterate! visit v next)
    ;; from visit[v] with the condition true, a body of j actions matching at v reaches v + j
    (define go (&& (vector-ref visit v) (vector-ref conds v)))
    (unless (certainly-false? go)
      (let loop ([j 0] [m #t])
        (when (>= j 1) (join! next (+ v j) (&& go (is len j) m)))
        (when (and (< j B) (< (+ v j) n))
          (loop (+ j 1) (&& m (is (vector-ref holes j) (vector-ref acts (+ v j)))))))))
  (cond
    [(eq? bound 'real)
     (define visit (vector-copy reach))
     (for ([v (in-range (+ n 1))])
       (join! out v (&& (vector-ref visit v) (! (vector-ref conds v))))
       (iterate! visit v visit))
     out]
    [else
     (let loop ([visit (vector-copy reach)] [t 0])
       (if (= t bound)
           (for/vector ([o out] [x visit]) (|| o x)) ; the silent exit after `bound` iterations
           (let ([next (empty-reach n)])
             (for ([v (in-range (+ n 1))])
               (join! out v (&& (vector-ref visit v) (! (vector-ref conds v))))
               (iterate! visit v next))
             (loop next (+ t 1)))))]))

;; `top?`: the sketch's own sequence, whose last slot ends the run (a nested body's does not).
(define (step-seq holes reach acts rows n bound [top? #f])
  (define final (and top? (pair? holes) (last holes)))
  (for/fold ([reach reach]) ([h holes])
    (cond [(block-hole? h) (step-block h reach acts n (eq? h final))]
          [(if-hole? h) (step-if h reach acts rows n)]
          [(while-hole? h) (step-while h reach acts rows n bound)]
          [(seq-if-hole? h) (step-seq-if h reach acts rows n)]
          [(seq-while-hole? h) (step-seq-while h reach acts rows n)]
          [else (step-repeat h reach acts rows n)])))

(define (step-seq-if h reach acts rows n)
  (define p (seq-if-hole-percept h))
  (define then-reach (for/vector ([r reach] [row rows]) (&& r (holds p row))))
  (define else-reach (for/vector ([r reach] [row rows]) (&& r (! (holds p row)))))
  (define a (step-seq (seq-if-hole-then h) then-reach acts rows n 'real))
  (define b (step-seq (seq-if-hole-else h) else-reach acts rows n 'real))
  (for/vector ([x a] [y b]) (|| x y)))

;; Visits in increasing v, as step-while; the body is encoded from v alone (a start vector true at v
;; only) and may end at any w >= v. w = v is an iteration that emitted nothing with the condition
;; true: the same state again, so the DSL loops forever; that path is dropped (it reaches nothing).
(define (step-seq-while h reach acts rows n)
  (define p (seq-while-hole-percept h))
  (define neg (seq-while-hole-neg h))
  (define conds (for/vector ([row rows]) (loop-cond p neg row)))
  (define visit (vector-copy reach))
  (define out (empty-reach n))
  (for ([v (in-range (+ n 1))])
    (define here (vector-ref visit v))
    (vector-set! out v (&& here (! (vector-ref conds v))))
    (define go (&& here (vector-ref conds v)))
    (unless (certainly-false? go)
      (define start (empty-reach n))
      (vector-set! start v #t)
      (define after (step-seq (seq-while-hole-body h) start acts rows n 'real))
      (for ([w (in-range (+ v 1) (+ n 1))])
        (join! visit w (&& go (vector-ref after w))))))
  out)

;; A run's end depends only on where the body starts, so its positions grow strictly until an
;; iteration emits nothing (then they stay) or fails (then it is lost): after n + 1 iterations nothing
;; changes, and a count c reads the vector after min(c, n + 1) iterations.
;; The body is encoded once per start position v (where it ends from v alone) and the iterations
;; follow those transfers, which is much smaller than re-encoding the body for every iteration.
(define (step-repeat h reach acts rows n)
  (define counts (repeat-hole-counts h))
  (define transfer (make-hash))
  (define (ends v)
    (hash-ref! transfer v
               (lambda ()
                 (define start (empty-reach n))
                 (vector-set! start v #t)
                 (step-seq (repeat-hole-body h) start acts rows n 'real))))
  (define after
    (for/fold ([done (list reach)] #:result (list->vector (reverse done)))
              ([_ (in-range (min (apply max counts) (+ n 1)))])
      (define next (empty-reach n))
      (for ([v (in-range (+ n 1))])
        (define r (vector-ref (car done) v))
        (unless (certainly-false? r)
          (define e (ends v))
          (for ([w (in-range v (+ n 1))])
            (join! next w (&& r (vector-ref e w))))))
      (cons next done)))
  (for/vector ([w (in-range (+ n 1))])
    (apply || (for/list ([k counts])
                (&& (= (repeat-hole-count h) k) (vector-ref (vector-ref after (min k (+ n 1))) w))))))

;; A demonstration as the interpreter reads it: its n actions, and its n + 1 perception rows (lists of
;; Booleans). Read once per query: a model is checked on the same demonstrations again and again.
(struct trace (acts rows n))

(define (read-trace demo num-percepts)
  (define acts (list->vector (first demo)))
  (define n (vector-length acts))
  (define flat (list->vector (map (lambda (b) (= b 1)) (second demo))))
  (trace acts
         (for/vector ([v (in-range (+ n 1))])
           (for/list ([k num-percepts]) (vector-ref flat (+ (* v num-percepts) k))))
         n))

;; Whether a run of the holes on one trace can end where it ends: a Boolean term over the holes, or
;; #t / #f for concrete holes.
(define (ends-at-end holes t loop-bound)
  (define n (trace-n t))
  (define start (empty-reach n))
  (vector-set! start 0 #t)
  (vector-ref (step-seq holes start (trace-acts t) (trace-rows t) n loop-bound #t) n))

;; the run must end exactly where the demonstration ends
(define (run-demo holes t loop-bound)
  (assert (ends-at-end holes t loop-bound)))

;; Whether concrete holes (`concrete-hole`) reproduce the trace.
(define (reproduces? holes t loop-bound)
  (eq? #t (ends-at-end holes t loop-bound)))

;; The hole with every symbolic constant replaced by its value in `sol` (a complete solution).
(define (concrete-hole h sol)
  (define (ev x) (evaluate x sol))
  (define (each hs) (for/list ([x hs]) (concrete-hole x sol)))
  (match h
    [(block-hole len acts) (block-hole (ev len) (map ev acts))]
    [(if-hole p t e) (if-hole (ev p) (concrete-hole t sol) (concrete-hole e sol))]
    [(while-hole p neg b) (while-hole (ev p) (ev neg) (concrete-hole b sol))]
    [(seq-while-hole p neg b) (seq-while-hole (ev p) (ev neg) (each b))]
    [(seq-if-hole p t e) (seq-if-hole (ev p) (each t) (each e))]
    [(repeat-hole c counts b) (repeat-hole (ev c) counts (each b))]))

(define (hole-constants h)
  (match h
    [(block-hole len acts) (cons len acts)]
    [(if-hole p t e) (append (list p) (hole-constants t) (hole-constants e))]
    [(while-hole p neg b) (append (list p neg) (hole-constants b))]
    [(seq-while-hole p neg b) (list* p neg (append-map hole-constants b))]
    [(seq-if-hole p t e) (cons p (append-map hole-constants (append t e)))]
    [(repeat-hole c _ b) (cons c (append-map hole-constants b))]))

(define (block-value h sol)
  (define len (evaluate (block-hole-len h) sol))
  (for/list ([a (block-hole-acts h)] [j len]) (evaluate a sol)))

(define (hole-value h sol)
  (match h
    [(block-hole _ _) (list 'block (block-value h sol))]
    [(if-hole p t e) (list 'if (evaluate p sol) (block-value t sol) (block-value e sol))]
    [(while-hole p neg b) (list 'while (evaluate p sol) (if (evaluate neg sol) 1 0) (block-value b sol))]
    [(seq-while-hole p neg b)
     (list 'while-seq (evaluate p sol) (if (evaluate neg sol) 1 0) (for/list ([x b]) (hole-value x sol)))]
    [(seq-if-hole p t e)
     (list 'if-seq (evaluate p sol) (for/list ([x t]) (hole-value x sol)) (for/list ([x e]) (hole-value x sol)))]
    [(repeat-hole c _ b) (list 'repeat (evaluate c sol) (for/list ([x b]) (hole-value x sol)))]))

(define (block-equals h acts)
  (apply && (= (block-hole-len h) (length acts))
         (for/list ([a acts] [x (block-hole-acts h)]) (= x a))))

;; The canonical order of fillings (plans_py.synth.backend): a filling's key is its holes' values, slot
;; by slot in the order of its answer line: a block's length, then its actions, each read as 0 past
;; the length (an unused hole never tells two fillings apart); a perception index; a while's negation
;; as 0/1; a REPEAT count; then the blocks or bodies. Each term comes with its least value, below which
;; there is nothing to ask.
(define (block-key h least-len)
  (define len (block-hole-len h))
  (cons (cons len least-len)
        (for/list ([a (block-hole-acts h)] [j (in-naturals)]) (cons (if (> len j) a 0) 0))))

(define (flag b) (if b 1 0))

(define (hole-key h)
  (match h
    [(block-hole _ _) (block-key h 0)]
    [(if-hole p t e) (append (list (cons p 0)) (block-key t 0) (block-key e 0))]
    [(while-hole p neg b) (append (list (cons p 0) (cons (flag neg) 0)) (block-key b 1))]
    [(seq-while-hole p neg b) (append (list (cons p 0) (cons (flag neg) 0)) (append-map hole-key b))]
    [(seq-if-hole p t e) (append (list (cons p 0)) (append-map hole-key t) (append-map hole-key e))]
    [(repeat-hole c counts b) (cons (cons c (apply min counts)) (append-map hole-key b))]))

;; "The holes are this filling", on the effective holes only.
(define (filling-equals holes fills)
  (unless (and (list? fills) (= (length fills) (length holes)))
    (error 'query "excluded fills ~a do not fit the sketch" fills))
  (apply && (for/list ([h holes] [f fills])
              (match* (h f)
                [((block-hole _ _) (list 'block acts)) (block-equals h acts)]
                [((if-hole p t e) (list 'if P T E)) (&& (= p P) (block-equals t T) (block-equals e E))]
                [((while-hole p neg b) (list 'while P NEG B)) (&& (= p P) (if (= NEG 1) neg (! neg)) (block-equals b B))]
                [((seq-while-hole p neg b) (list 'while-seq P NEG B))
                 (&& (= p P) (if (= NEG 1) neg (! neg)) (filling-equals b B))]
                [((seq-if-hole p t e) (list 'if-seq P T E)) (&& (= p P) (filling-equals t T) (filling-equals e E))]
                [((repeat-hole c _ b) (list 'repeat C B)) (&& (= c C) (filling-equals b B))]
                [(_ _) (error 'query "excluded fill ~a does not fit the sketch" f)]))))

(define (optional-fields q name)
  (match (assq name (cdr q))
    [(cons _ vs) vs]
    [#f '()]))

(define (fields q name)
  (match (assq name (cdr q))
    [(cons _ vs) vs]
    [#f (error 'query "missing field ~a" name)]))
(define (field q name) (car (fields q name)))

;; The (limit N) of a query: how many fillings to answer with (1 without the field).
(define (answer-limit q)
  (match (optional-fields q 'limit)
    ['() 1]
    [(list (? exact-positive-integer? n)) n]
    [other (error 'query "limit ~a is not one positive integer" other)]))

;; Answer query q, passing each answer line's datum to `emit` as soon as it is found: a filling, then
;; (with a limit above 1) further fillings, each excluded from the next check by a blocking clause on
;; its effective holes, until the limit or an (unsat).
(define (answer-each q emit)
  (hash-clear! term-cache)
  (clear-vc!)
  (clear-terms!)
  (define num-actions (field q 'actions))
  (define num-percepts (field q 'percepts))
  (define loop-bound (field q 'loop))
  (define limit (answer-limit q))
  (when (and (not (eq? loop-bound 'real)) (ormap nested-slot? (fields q 'sketch)))
    (error 'query "nested sketches (while-seq, if-seq, repeat) need (loop real), not (loop ~a)" loop-bound))
  (define holes (for/list ([slot (fields q 'sketch)]) (make-hole slot num-actions num-percepts)))
  (for ([fills (optional-fields q 'exclude)])
    (unless (= (length fills) (length holes)) (error 'query "excluded filling ~a does not fit the sketch" fills))
    (assert (! (filling-equals holes fills))))
  ;; Counterexample-guided: z3 first sees the hole ranges, the exclusions and the first demonstration
  ;; only. A model is run on every other demonstration with its holes made concrete (the same
  ;; interpreter, which then folds to #t or #f without building a formula); the first one it does not
  ;; reproduce joins the formula and z3 checks again. Most fillings that fit one or two demonstrations
  ;; fit all ten, so the formula is a fraction of all the demonstrations' (most of a query's time is
  ;; building and encoding it), and the models are exactly the fillings that reproduce every
  ;; demonstration: unsat on some of them is unsat on all, and no model skips a check.
  (define solver (current-solver))
  (define constants (append-map hole-constants holes))
  (solver-clear solver)
  (solver-assert solver (list (vc-assumes (vc)) (vc-asserts (vc))))
  (define demos (for/vector ([demo (fields q 'demos)]) (read-trace demo num-percepts)))
  (define asked (make-vector (vector-length demos) #f))
  (define (ask-demo! i)
    (vector-set! asked i #t)
    (define post (result-state (with-vc vc-true (run-demo holes (vector-ref demos i) loop-bound))))
    (solver-assert solver (list (vc-assumes post) (vc-asserts post))))
  (when (positive? (vector-length demos))
    (ask-demo! 0))
  ;; A complete model that reproduces every demonstration and meets `extra` (asserted for this check
  ;; only, in a scope popped before a demonstration joins, so the demonstrations stay), or #f.
  (define (check-under extra)
    (let retry ()
      (solver-push solver)
      (solver-assert solver extra)
      (define sol (solver-check solver))
      (solver-pop solver 1)
      (cond
        [(sat? sol)
         (define complete (complete-solution sol constants))
         (define concrete (for/list ([h holes]) (concrete-hole h complete)))
         (define failing
           (for/first ([i (in-range (vector-length demos))]
                       #:unless (vector-ref asked i)
                       #:unless (reproduces? concrete (vector-ref demos i) loop-bound))
             i))
         (cond
           [failing (ask-demo! failing) (retry)]
           [else complete])]
        [(unsat? sol) #f]
        [else (error 'query "z3 answered neither sat nor unsat: ~a" sol)])))
  ;; The answer is the least model in the canonical order (`hole-key`): key term by key term, ask for a
  ;; smaller value until there is none, then keep the term at its least for the terms after it. It is
  ;; a function of the query alone, the same whatever model z3 found first, so the z3 backend, which
  ;; descends the same way, gives the same fillings.
  (define key (append-map hole-key holes))
  (define (least sol)
    (for/fold ([sol sol] [fixed '()] #:result sol) ([term+least key])
      (define term (car term+least))
      (let descend ([sol sol])
        (define value (evaluate term sol))
        (define smaller (and (> value (cdr term+least)) (check-under (cons (< term value) fixed))))
        (if smaller (descend smaller) (values sol (cons (= term value) fixed))))))
  ;; Each answer line is the least filling not answered before: its blocking clause joins the formula.
  (let loop ([found 0])
    (define sol (check-under '()))
    (cond
      [sol
       (define fills (for/list ([h holes]) (hole-value h (least sol))))
       (emit (cons 'sat fills))
       (when (< (+ found 1) limit)
         (solver-assert solver (list (! (filling-equals holes fills))))
         (loop (+ found 1)))]
      [else (emit (list 'unsat))]))
  (solver-clear solver))

;; The first answer to query q (its only one without a limit), as a datum.
(define (answer q)
  (let/ec return (answer-each q return)))

;; Modern z3 lists Rosette's define-fun'd subterms in its models, and Rosette 4's model decoder
;; inlines them (exponentially, in practice it hangs): ask z3 for the declared constants only.
(define z3-options
  (hash ':auto-config 'true ':produce-unsat-cores 'false ':smt.relevancy 2 ':model.user_functions 'false))

;; Use z3 at `path` (#f or "": $PLANS_Z3 if set and not empty, else Rosette's own z3), with `tactic`
;; (#f or "": z3's own default) as its default tactic. Rosette prints an option's value with `display`,
;; so the tactic goes as a symbol whose name carries SMT-LIB's |...| quotes.
(define (use-z3! path [tactic #f])
  (define (given s) (and s (not (string=? s "")) s))
  (define chosen (or (given path) (given (getenv "PLANS_Z3"))))
  (define options (if (given tactic)
                      (hash-set z3-options ':tactic.default_tactic (string->symbol (format "|~a|" tactic)))
                      z3-options))
  (current-solver (if chosen (z3 #:path chosen #:options options) (z3 #:options options))))

(define (write-line datum)
  (write datum) (newline) (flush-output))

;; Answer one query on stdout as the worker would: each answer line as it is found, and a Racket
;; failure as a last line (error "message"). (The --emit-sketches files call this.)
(define (run-query q #:z3 [path #f] #:tactic [tactic #f] #:answer-each [answer-each-of answer-each])
  (use-z3! path tactic)
  (with-handlers ([exn:fail? (lambda (e) (write-line (list 'error (exn-message e))))])
    (answer-each-of q write-line)))

;; The line protocol: (ready VERSION), then the answer lines of each query line until end of input.
;; `answer-each-of` is answer-each, or another function of (query emit) (check.rkt's).
(define (serve answer-each-of)
  (define args (current-command-line-arguments))
  (define (arg i) (and (> (vector-length args) i) (vector-ref args i)))
  (use-z3! (arg 0) (arg 1))
  (write-line (list 'ready (version)))
  (let loop ()
    (define q (read))
    (unless (eof-object? q)
      (with-handlers ([exn:fail? (lambda (e) (write-line (list 'error (exn-message e))))])
        (answer-each-of q write-line))
      (loop))))

(module+ main
  (serve answer-each))

(module+ test
  (require rackunit)
  (use-z3! #f)
  ;; A demonstration: actions, and per position the perception vector (as 0/1), flattened.
  (define (q sketch loop . demos)
    `(query (actions 3) (percepts 2) (loop ,loop) (sketch ,@sketch) (demos ,@demos)))
  ;; move move turn, with percept 0 true at positions 0 and 1 (front clear), false at 2 and 3.
  (define demo-a '((0 0 1) (1 0 1 0 0 1 0 1)))
  ;; move turn: percept 0 true at 0 only.
  (define demo-b '((0 1) (1 1 0 0 0 0)))

  (test-case "a block fills with the demonstration's actions"
    (check-equal? (answer (q '((block 3)) 'real demo-a)) '(sat (block (0 0 1)))))
  (test-case "a block too short for the demonstration is unsat"
    (check-equal? (answer (q '((block 2)) 'real demo-a)) '(unsat)))
  (test-case "two demonstrations with different actions need a loop"
    (check-equal? (answer (q '((block 3)) 'real demo-a demo-b)) '(unsat))
    (define reply (answer (q '((block 0) (while 1) (block 1)) 'real demo-a demo-b)))
    (check-equal? (car reply) 'sat)
    (check-match reply `(sat (block ()) (while 0 0 (0)) (block (1)))))
  (test-case "a model of the first demonstration that the second refutes is not answered"
    ;; demo 1 alone: a loop on percept 0 or on percept 1 fits (both true at 0 and 1, false at 2); demo 2
    ;; has percept 1 true at its exit, so only percept 0 fits both
    (define d1 '((0 0 1) (1 1 1 1 0 0 0 0)))
    (define d2 '((0 1) (1 0 0 1 0 0)))
    (define (all-fills . demos)
      (define out '())
      (answer-each (append (apply q '((block 0) (while 1) (block 1)) 'real demos) '((limit 10)))
                   (lambda (d) (set! out (cons d out))))
      (list->set (filter (lambda (d) (eq? (car d) 'sat)) out)))
    (check-equal? (all-fills d1 d2) (set '(sat (block ()) (while 0 0 (0)) (block (1)))))
    (check-equal? (all-fills d2 d1) (all-fills d1 d2))
    (check-true (> (set-count (all-fills d1)) 1)))
  (test-case "the run must end where the demonstration ends"
    (check-equal? (answer (q '((block 4)) 'real '((0) (1 0 1 0)))) '(sat (block (0))))
    (check-equal? (answer (q '((block 0) (while 1) (block 0)) 'real '((0 0) (1 0 1 0 1 0)))) '(unsat)))
  (test-case "a bounded loop exits silently after N iterations"
    ;; percept 0 holds everywhere, percept 1 alternates: only `while p0` runs at every position
    (define three-moves '((0 0 0) (1 1 1 0 1 1 1 0)))
    (check-equal? (car (answer (q '((block 0) (while 1) (block 0)) 2 three-moves))) 'unsat)
    (check-match (answer (q '((block 0) (while 1) (block 1)) 2 three-moves))
                 `(sat (block ()) (while 0 0 (0)) (block (0)))))
  (test-case "an if reads the perception at the current position"
    ;; percept 1 is the same in both demonstrations, so only percept 0 can tell them apart
    (check-match (answer (q '((block 0) (if 1) (block 0)) 'real '((0) (1 1 0 0)) '((1) (0 1 0 0))))
                 `(sat (block ()) (if 0 (0) (1)) (block ()))))
  (test-case "excluded fillings are not answered again"
    ;; move move turn and move turn: the loop on percept 0 starts at 0 or after one move, nothing else fits
    (define (ask . excluded)
      (answer (append (q '((block 1) (while 1) (block 1)) 'real demo-a demo-b) `((exclude ,@excluded)))))
    (define first (ask))
    (define second (ask (cdr first)))
    (check-equal? (list->set (list first second))
                  (set '(sat (block ()) (while 0 0 (0)) (block (1))) '(sat (block (0)) (while 0 0 (0)) (block (1)))))
    (check-equal? (ask (cdr first) (cdr second)) '(unsat)))
  (test-case "a nested while runs its body sequence at every visit"
    ;; while p0: if p1 then move else turn. p1 alternates, p0 turns false at the end.
    (define demo '((0 1 0 1) (1 1 1 0 1 1 1 0 0 0)))
    (check-match (answer (q '((block 0) (while-seq ((if 1))) (block 1)) 'real demo))
                 `(sat (block ()) (while-seq 0 0 ((if 1 (0) (1)))) (block ())))
    ;; a body of actions alone cannot follow the alternation
    (check-equal? (answer (q '((block 0) (while-seq ((block 1))) (block 1)) 'real demo)) '(unsat)))
  (test-case "an iteration that emits nothing while the condition holds loops forever"
    ;; while p0: if p1: turn, then move. Demo A's first iteration emits nothing with p0 true: a silent
    ;; exit would fit it; the real loop never ends. Demo B alone fits.
    (define (ask . demos) (answer (apply q '((while-seq ((if 1))) (block 1)) 'real demos)))
    (check-equal? (ask '((0) (1 0 0 0)) '((1 0) (1 1 0 1 1 0))) '(unsat))
    (check-equal? (car (ask '((1 0) (1 1 0 1 1 0)))) 'sat))
  (test-case "a repeat runs its body the count's number of times"
    ;; if p0 then move else turn, three times: p0 true, false, true
    (define demo '((0 1 0) (1 0 0 0 1 0 0 0)))
    (check-match (answer (q '((repeat (2 3) ((if 1))) (block 0)) 'real demo))
                 `(sat (repeat 3 ((if 0 (0) (1)))) (block ())))
    (check-equal? (answer (q '((repeat (2) ((if 1))) (block 0)) 'real demo)) '(unsat)))
  (test-case "a repeat reached under a symbolic guard (regression: a body cached under a path condition)"
    ;; REPEAT 2: if p0 then move; then move. After a block that may be empty the reach is symbolic.
    (check-equal? (car (answer (q '((block 2) (repeat (2) ((if 1) (block 0))) (block 2)) 'real
                                  '((0) (0 1 0 1)) '((0 0 0) (1 0 1 0 1 0 1 0)))))
                  'sat))
  (test-case "nested fillings are excluded on their effective holes"
    (define demo '((0 1 0) (1 0 0 0 1 0 0 0)))
    (define (ask . excluded)
      (answer (append (q '((repeat (2 3) ((if 1))) (block 1)) 'real demo) `((exclude ,@excluded)))))
    (define found
      (let loop ([excluded '()])
        (define reply (apply ask excluded))
        (if (eq? (car reply) 'sat) (loop (cons (cdr reply) excluded)) excluded)))
    ;; repeat 3 of the if, or repeat 2 of it and a final move; every answer distinct
    (check-equal? (list->set found)
                  (set '((repeat 3 ((if 0 (0) (1)))) (block ())) '((repeat 2 ((if 0 (0) (1)))) (block (0))))))
  (test-case "nested sketches need real loops"
    (check-exn #rx"need \\(loop real\\)" (lambda () (answer (q '((repeat (2) ((if 1)))) 2 '((0) (1 0 0 0)))))))
  (test-case "a malformed query is an error line, not a crash"
    (check-exn exn:fail? (lambda () (answer '(query (actions 5)))))
    (check-regexp-match #rx"^[(]error " (with-output-to-string (lambda () (run-query '(query (actions 5))))))
    (use-z3! #f))
  (test-case "with a limit, the fillings come one line each, then unsat"
    ;; the loop on percept 0 starts at 0 or after one move: two fillings
    (define base (q '((block 1) (while 1) (block 1)) 'real demo-a demo-b))
    (define (lines limit . excluded)
      (define out '())
      (answer-each (append base `((exclude ,@excluded) (limit ,limit))) (lambda (d) (set! out (cons d out))))
      (reverse out))
    (define all (lines 5))
    (check-equal? (map car all) '(sat sat unsat))
    (check-equal? (list->set (map cdr (take all 2)))
                  (set '((block ()) (while 0 0 (0)) (block (1))) '((block (0)) (while 0 0 (0)) (block (1)))))
    (check-equal? (length (lines 1)) 1)
    (check-equal? (map car (lines 2)) '(sat sat))
    ;; the same set as asking again with the found fillings excluded, as plans_py did before limits
    (define first (answer base))
    (check-equal? (map car (lines 3 (cdr first))) '(sat unsat))
    (check-exn #rx"limit" (lambda () (lines 0))))
  (test-case "z3 with the preprocessing tactic answers the same"
    (use-z3! #f "(then simplify propagate-values solve-eqs elim-uncnstr smt)")
    (check-equal? (answer (q '((block 3)) 'real demo-a)) '(sat (block (0 0 1))))
    (check-equal? (answer (q '((block 3)) 'real demo-a demo-b)) '(unsat))
    (use-z3! #f)))
