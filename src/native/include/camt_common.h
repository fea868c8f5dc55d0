/* Conventions shared by the C cores (plant and controller) and the FMI layer.
 *
 * Every core function that can fail returns one of the codes below and writes a full-sentence
 * message into the model's `message` buffer (CAMT_MESSAGE_SIZE bytes, NUL-terminated). A
 * rejected call leaves the model exactly as it was (CAMT_BAD_INPUT) or rolls it back
 * (CAMT_BAD_STATE). The cores never allocate, never print and know nothing of FMI. */
#ifndef CAMT_COMMON_H
#define CAMT_COMMON_H

#define CAMT_MESSAGE_SIZE 1024

typedef enum {
    CAMT_OK = 0,        /* done */
    CAMT_BAD_INPUT = 1, /* an argument, input or parameter is invalid; nothing changed */
    CAMT_BAD_STATE = 2  /* the step produced a non-finite state or chattered; rolled back */
} CamtStatus;

#endif /* CAMT_COMMON_H */
