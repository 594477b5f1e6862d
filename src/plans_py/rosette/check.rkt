#lang rosette
;; An independent check of worker.rkt: the same queries, answered by a plain recursive interpreter.
;;
;; worker.rkt hand-compiles each sketch into reachability vectors over concrete positions (fast, but
;; a bespoke encoding). This file instead does what Rosette's own sdsl examples do: it builds the
;; program as symbolic values (every hole a define-symbolic* constant, shared by every demonstration
;; and loop iteration) and runs the sketch language's ordinary interpreter on it, with a symbolic
;; position, letting Rosette's symbolic evaluation produce the formula; `solve` answers it. It speaks
;; worker.rkt's line protocol (`racket check.rkt [Z3-PATH]`, the same (ready ...) line, queries and
;; answers), so tests/test_rosette_check.py can ask both the same random queries and compare
;; sat/unsat. Only the query parsing and the line loop are shared with worker.rkt; the semantics are
;; written again here, from docs/synthesizer.md ("The sketch language"):
;;   * a block of 0..MAX actions emits its first LEN action holes, each equal to the demonstration's
;;     action at the current position (and the position stays inside the trace);
;;   * an if reads the perception vector at the current position, then runs one branch;
;;   * a while re-checks its (possibly negated) condition before every iteration; with (loop real)
;;     it runs until the condition is false, and a demonstration of n actions allows at most n + 1
;;     checks (every body emits an action), so a condition still true after them is infeasible; with
;;     (loop N) it exits silently after N iterations;
;;   * the run must end exactly at the end of the demonstration.
;; It is slow (the position is a symbolic term that grows with every slot), so it is for small
;; queries in tests only.

(require "worker.rkt")

(provide check-answer)

(define (int-in lo hi)
  (define-symbolic* k integer?)
  (assert (&& (<= lo k) (<= k hi)))
  k)

;; The symbolic program: (block LEN (A ...)) | (if P BLOCK BLOCK) | (while P NEG BLOCK).
(define (symbolic-block min-len max-len num-actions)
  (list 'block (int-in min-len max-len) (for/list ([_ max-len]) (int-in 0 (- num-actions 1)))))

(define (symbolic-statement slot num-actions num-percepts)
  (match slot
    [(list 'block m) (symbolic-block 0 m num-actions)]
    [(list 'if m)
     (define then (symbolic-block 0 m num-actions))
     (define else (symbolic-block 0 m num-actions))
     (assert (>= (+ (second then) (second else)) 1)) ; an if with two empty branches is a no-op
     (list 'if (int-in 0 (- num-percepts 1)) then else)]
    [(list 'while m)
     (define-symbolic* neg boolean?)
     (list 'while (int-in 0 (- num-percepts 1)) neg (symbolic-block 1 m num-actions))]))

;; The interpreter: each function takes the position (actions emitted so far) and returns the next.
(define (run-block block pos acts)
  (match-define (list 'block len holes) block)
  (for/fold ([pos pos]) ([hole holes] [j (in-naturals)])
    (if (< j len)
        (begin
          (assert (< pos (vector-length acts)))
          (assert (= hole (vector-ref acts pos)))
          (+ pos 1))
        pos)))

(define (sense percept neg pos rows)
  (define value (list-ref (vector-ref rows pos) percept))
  (if neg (! value) value))

(define (run-while statement pos acts rows bound)
  (match-define (list 'while percept neg body) statement)
  (let loop ([pos pos] [checks (+ (vector-length acts) 1)] [iterations 0])
    (cond
      [(and (number? bound) (= iterations bound)) pos] ; the bounded loop's silent exit
      [(= checks 0) (assert (! (sense percept neg pos rows))) pos]
      [else (if (sense percept neg pos rows)
                (loop (run-block body pos acts) (- checks 1) (+ iterations 1))
                pos)])))

(define (run-statement statement pos acts rows bound)
  (match statement
    [(list 'block _ _) (run-block statement pos acts)]
    [(list 'if percept then else)
     (if (sense percept #f pos rows) (run-block then pos acts) (run-block else pos acts))]
    [(list 'while _ _ _) (run-while statement pos acts rows bound)]))

(define (run-demo program demo num-percepts bound)
  (define acts (list->vector (first demo)))
  (define flat (list->vector (map (lambda (b) (= b 1)) (second demo))))
  (define rows (for/vector ([v (in-range (+ (vector-length acts) 1))])
                 (for/list ([k num-percepts]) (vector-ref flat (+ (* v num-percepts) k)))))
  (define end (for/fold ([pos 0]) ([statement program]) (run-statement statement pos acts rows bound)))
  (assert (= end (vector-length acts))))

(define (block-answer block sol)
  (match-define (list 'block len holes) block)
  (for/list ([hole holes] [_ (evaluate len sol)]) (evaluate hole sol)))

(define (statement-answer statement sol)
  (match statement
    [(list 'block _ _) (list 'block (block-answer statement sol))]
    [(list 'if p then else) (list 'if (evaluate p sol) (block-answer then sol) (block-answer else sol))]
    [(list 'while p neg body) (list 'while (evaluate p sol) (if (evaluate neg sol) 1 0) (block-answer body sol))]))

(define (constants statement)
  (match statement
    [(list 'block len holes) (cons len holes)]
    [(list 'if p then else) (cons p (append (constants then) (constants else)))]
    [(list 'while p neg body) (list* p neg (constants body))]))

;; A query to its answer, in worker.rkt's format.
(define (check-answer q)
  (clear-vc!)
  (clear-terms!)
  (define num-actions (field q 'actions))
  (define num-percepts (field q 'percepts))
  (define bound (field q 'loop))
  (define program (for/list ([slot (fields q 'sketch)]) (symbolic-statement slot num-actions num-percepts)))
  (define sol (solve (for ([demo (fields q 'demos)]) (run-demo program demo num-percepts bound))))
  (if (sat? sol)
      (let ([complete (complete-solution sol (append-map constants program))])
        (cons 'sat (for/list ([statement program]) (statement-answer statement complete))))
      (list 'unsat)))

(module+ main
  (serve (lambda (q emit) (emit (check-answer q)))))

(module+ test
  (require rackunit)
  (use-z3! #f)
  (define (q sketch loop . demos)
    `(query (actions 3) (percepts 2) (loop ,loop) (sketch ,@sketch) (demos ,@demos)))
  (define demo-a '((0 0 1) (1 0 1 0 0 1 0 1)))
  (define demo-b '((0 1) (1 1 0 0 0 0)))
  (test-case "the interpreter agrees with worker.rkt on sat/unsat"
    (for ([query (list (q '((block 3)) 'real demo-a)
                       (q '((block 2)) 'real demo-a)
                       (q '((block 3)) 'real demo-a demo-b)
                       (q '((block 0) (while 1) (block 1)) 'real demo-a demo-b)
                       (q '((block 0) (while 1) (block 0)) 'real '((0 0) (1 0 1 0 1 0)))
                       (q '((block 0) (while 1) (block 1)) 2 '((0 0 0) (1 1 1 0 1 1 1 0)))
                       (q '((block 0) (if 1) (block 0)) 'real '((0) (1 1 0 0)) '((1) (0 1 0 0))))])
      (check-equal? (car (check-answer query)) (car (answer query)) (format "~s" query)))))
