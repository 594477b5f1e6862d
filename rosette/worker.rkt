#lang rosette
;; plans-py Rosette 4 worker: answers sketch queries read from stdin, one S-expression per line.
;;
;; Started once per Python worker (racket worker.rkt [Z3-PATH]); it prints (ready VERSION) and then
;; answers every query line with exactly one line:
;;   (sat FILL ...)   one FILL per sketch slot:  (block (A ...))  (if P (A ...) (A ...))  (while P NEG (A ...))
;;   (unsat)
;;   (error "Racket's message")
;; A query is
;;   (query (actions A) (percepts P) (loop real | N) (sketch SLOT ...) (demos DEMO ...))
;;   SLOT = (block MAX) | (if BRANCH-MAX) | (while BODY-MAX)
;;   DEMO = ((a0 a1 ... a_{n-1}) (b_0 b_1 ... b_{(n+1)P-1}))   actions; perceptions flattened row-major, 0/1
;;
;; The interpreter below runs a sketch on one concrete perception trace. Holes are symbolic constants
;; created once per query and shared by every demonstration and every loop iteration; the position in
;; the trace (number of actions emitted so far) is a symbolic integer. Reading past the trace is an
;; out-of-range vector-ref, which Rosette turns into an assertion, so such paths are infeasible.
;; A while loop re-checks its condition before every iteration until it is false; a trace of n
;; actions allows at most n + 1 checks (every iteration emits an action), so the unrolling bound comes
;; from the data, and running out of checks is infeasible, never a silent exit. With (loop N) the loop
;; instead exits silently after N iterations, as the original PLANS constructs did.

(require rosette/solver/smt/z3 racket/port)

(struct block-hole (len acts))
(struct if-hole (percept then else))
(struct while-hole (percept neg body))

(define (int-hole lo hi)
  (define-symbolic* h integer?)
  (assert (&& (<= lo h) (<= h hi)))
  h)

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
     (while-hole (int-hole 0 (- num-percepts 1)) neg (make-block 1 b num-actions))]))

;; The interpreter runs a sketch on one concrete trace over *sets of positions*: `reach` is a vector
;; of n + 1 symbolic Booleans, reach[v] meaning "the run is at position v" (v actions emitted so far).
;; Positions are concrete, so perceptions and actions are read from the trace directly and the only
;; symbolic values are the holes; Rosette folds the many #f entries away as it goes.

(define (empty-reach n) (make-vector (+ n 1) #f))

(define (join! out v guard)
  (vector-set! out v (|| (vector-ref out v) guard)))

;; Every way an action block of 0..N actions can run from a reachable v: length j, and its first j
;; holes equal to the demo's next j actions.
(define (step-block h reach acts n)
  (define out (empty-reach n))
  (define len (block-hole-len h))
  (define holes (list->vector (block-hole-acts h)))
  (define N (vector-length holes))
  (for ([v (in-range (+ n 1))])
    (define r (vector-ref reach v))
    (let loop ([j 0] [m #t])
      (join! out (+ v j) (&& r (= len j) m))
      (when (and (< j N) (< (+ v j) n))
        (loop (+ j 1) (&& m (= (vector-ref holes j) (vector-ref acts (+ v j))))))))
  out)

;; The value of a perception hole on one concrete perception vector.
(define (holds p row)
  (apply || (for/list ([b row] [k (in-naturals)] #:when b) (= p k))))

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
  (define conds (for/vector ([row rows]) (let ([x (holds p row)]) (|| (&& neg (! x)) (&& (! neg) x)))))
  (define out (empty-reach n))
  (define (iterate! visit v next)
    ;; from visit[v] with the condition true, a body of j actions matching at v reaches v + j
    (define go (&& (vector-ref visit v) (vector-ref conds v)))
    (let loop ([j 0] [m #t])
      (when (>= j 1) (join! next (+ v j) (&& go (= len j) m)))
      (when (and (< j B) (< (+ v j) n))
        (loop (+ j 1) (&& m (= (vector-ref holes j) (vector-ref acts (+ v j))))))))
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

(define (run-demo holes demo num-percepts loop-bound)
  (define acts (list->vector (first demo)))
  (define n (vector-length acts))
  (define flat (list->vector (map (lambda (b) (= b 1)) (second demo))))
  (define rows (for/vector ([v (in-range (+ n 1))])
                 (for/list ([k num-percepts]) (vector-ref flat (+ (* v num-percepts) k)))))
  (define start (empty-reach n))
  (vector-set! start 0 #t)
  (define end
    (for/fold ([reach start]) ([h holes])
      (cond [(block-hole? h) (step-block h reach acts n)]
            [(if-hole? h) (step-if h reach acts rows n)]
            [else (step-while h reach acts rows n loop-bound)])))
  ;; the run must end exactly where the demonstration ends
  (assert (vector-ref end n)))

(define (hole-constants h)
  (match h
    [(block-hole len acts) (cons len acts)]
    [(if-hole p t e) (append (list p) (hole-constants t) (hole-constants e))]
    [(while-hole p neg b) (append (list p neg) (hole-constants b))]))

(define (block-value h sol)
  (define len (evaluate (block-hole-len h) sol))
  (for/list ([a (block-hole-acts h)] [j len]) (evaluate a sol)))

(define (hole-value h sol)
  (match h
    [(block-hole _ _) (list 'block (block-value h sol))]
    [(if-hole p t e) (list 'if (evaluate p sol) (block-value t sol) (block-value e sol))]
    [(while-hole p neg b) (list 'while (evaluate p sol) (if (evaluate neg sol) 1 0) (block-value b sol))]))

(define (fields q name)
  (match (assq name (cdr q))
    [(cons _ vs) vs]
    [#f (error 'query "missing field ~a" name)]))
(define (field q name) (car (fields q name)))

(define (answer q)
  (clear-vc!)
  (clear-terms!)
  (define num-actions (field q 'actions))
  (define num-percepts (field q 'percepts))
  (define loop-bound (field q 'loop))
  (define holes (for/list ([slot (fields q 'sketch)]) (make-hole slot num-actions num-percepts)))
  (define sol (solve (for ([demo (fields q 'demos)]) (run-demo holes demo num-percepts loop-bound))))
  (if (sat? sol)
      (let ([complete (complete-solution sol (append-map hole-constants holes))])
        (cons 'sat (for/list ([h holes]) (hole-value h complete))))
      (list 'unsat)))

(define (main)
  (define args (current-command-line-arguments))
  ;; Modern z3 lists Rosette's define-fun'd subterms in its models, and Rosette 4's model decoder
  ;; inlines them (exponentially, in practice it hangs): ask z3 for the declared constants only.
  (define options
    (hash ':auto-config 'true ':produce-unsat-cores 'false ':smt.relevancy 2 ':model.user_functions 'false))
  (current-solver
   (if (> (vector-length args) 0)
       (z3 #:path (vector-ref args 0) #:options options)
       (z3 #:options options)))
  (write (list 'ready (version))) (newline) (flush-output)
  (let loop ()
    (define q (read))
    (unless (eof-object? q)
      (define reply
        (with-handlers ([exn:fail? (lambda (e) (list 'error (exn-message e)))])
          (answer q)))
      (write reply) (newline) (flush-output)
      (loop))))

(main)
